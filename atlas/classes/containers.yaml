# Containers: objects that hold a liquid. A filled one is carried gently and upright.
classes:
  container:
    parent: object
    abstract: true
    description: Holds a liquid; filled, it must not be tilted or jerked.
    holds_liquid: true
    default_state: empty
    states:
      empty:  {max_acceleration: 5.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 1.5, allow_rotation: false, mode: lift}

  drinking_vessel:
    parent: container
    abstract: true
    description: Something drunk from (cup, mug, glass); open at the top, usually breakable.
    mass_kg: [0.1, 0.6]
    center_of_mass_m: [0.0, 0.0, 0.045]
    fragile: true
    states:
      empty:  {max_acceleration: 4.0}

  cup:
    parent: drinking_vessel
    description: A drinking cup with a handle (paper, Table I).
    shape: {kind: cylinder, radius: 0.04, height: 0.095}   # metres; origin at the base's centre
    mass_kg: [0.1, 0.4]
    center_of_mass_m: [0.0, 0.0, 0.04]
    states:
      empty:  {max_acceleration: 4.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 1.5, allow_rotation: false, mode: lift}
    grasps:
      - {name: handle, taxonomy: medium_wrap, approach: [-1, 0, 0]}
      - {name: side, taxonomy: large_diameter, approach: [0, 1, 0]}
      - {name: top, taxonomy: precision_sphere, approach: [0, 0, -1]}

  mug:
    parent: drinking_vessel
    description: A heavy ceramic mug with a handle; steadier than a cup when full.
    shape: {kind: cylinder, radius: 0.042, height: 0.1}   # metres; origin at the base's centre
    mass_kg: [0.25, 0.7]
    center_of_mass_m: [0.0, 0.0, 0.045]
    states:
      filled: {max_acceleration: 1.8}
    grasps:
      - {name: handle, taxonomy: medium_wrap, approach: [-1, 0, 0]}
      - {name: side, taxonomy: large_diameter, approach: [0, 1, 0]}

  glass:
    parent: drinking_vessel
    description: A drinking glass without a handle; spills most easily when full.
    shape: {kind: cylinder, radius: 0.035, height: 0.12}   # metres; origin at the base's centre
    mass_kg: [0.15, 0.5]
    center_of_mass_m: [0.0, 0.0, 0.05]
    states:
      filled: {max_acceleration: 1.2}
    grasps:
      - {name: side, taxonomy: medium_wrap, approach: [0, 1, 0]}
      - {name: top, taxonomy: precision_sphere, approach: [0, 0, -1]}

  bottle:
    parent: container
    description: A capped drink bottle; closed it may be tilted, opened it must stay upright.
    shape: {kind: cylinder, radius: 0.035, height: 0.25}   # metres; origin at the base's centre
    mass_kg: [0.03, 1.6]
    center_of_mass_m: [0.0, 0.0, 0.1]
    fragile: false
    default_state: filled
    states:
      empty:  {max_acceleration: 6.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 3.0, allow_rotation: true, mode: lift}
      open:   {max_acceleration: 1.5, allow_rotation: false, mode: lift,
               description: filled and uncapped}
    grasps:
      - {name: side, taxonomy: medium_wrap, approach: [0, 1, 0]}
      - {name: neck, taxonomy: small_diameter, approach: [0, 1, 0]}
      - {name: top, taxonomy: precision_disk, approach: [0, 0, -1]}

  milk_carton:
    parent: container
    description: An opened 1 l milk carton (paper, Table I); full, it is kept upright.
    shape: {kind: box, size: [0.07, 0.07, 0.2]}   # metres; origin at the base's centre
    mass_kg: [0.03, 1.1]
    center_of_mass_m: [0.0, 0.0, 0.1]
    fragile: false
    default_state: filled
    states:
      empty:  {max_acceleration: 5.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 2.5, allow_rotation: false, mode: lift}
    grasps:
      - {name: power, taxonomy: large_diameter, approach: [0, 1, 0]}
      - {name: top, taxonomy: prismatic_4_finger, approach: [0, 0, -1]}

  can:
    parent: container
    description: A drink or food can; opened and full it spills.
    shape: {kind: cylinder, radius: 0.033, height: 0.115}   # metres; origin at the base's centre
    mass_kg: [0.015, 0.45]
    center_of_mass_m: [0.0, 0.0, 0.06]
    fragile: false
    default_state: filled
    states:
      empty:  {max_acceleration: 6.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 2.0, allow_rotation: false, mode: lift}
    grasps:
      - {name: side, taxonomy: medium_wrap, approach: [0, 1, 0]}
      - {name: top, taxonomy: precision_disk, approach: [0, 0, -1]}

  jar:
    parent: container
    description: A glass jar with a screw lid; closed it may be tilted.
    shape: {kind: cylinder, radius: 0.045, height: 0.12}   # metres; origin at the base's centre
    mass_kg: [0.15, 1.2]
    center_of_mass_m: [0.0, 0.0, 0.06]
    fragile: true
    default_state: filled
    states:
      empty:  {max_acceleration: 4.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 2.5, allow_rotation: true, mode: lift}
    grasps:
      - {name: side, taxonomy: large_diameter, approach: [0, 1, 0]}
      - {name: lid, taxonomy: power_disk, approach: [0, 0, -1]}

  vase:
    parent: container
    description: A tall ceramic or glass vase (paper, Table I); with water and flowers it is carried slowly and upright.
    shape: {kind: cylinder, radius: 0.05, height: 0.25}   # metres; origin at the base's centre
    mass_kg: [0.3, 3.0]
    center_of_mass_m: [0.0, 0.0, 0.1]
    fragile: true
    states:
      empty:  {max_acceleration: 3.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 1.0, allow_rotation: false, mode: lift}
    grasps:
      - {name: power, taxonomy: large_diameter, approach: [0, 1, 0]}
      - {name: neck, taxonomy: medium_wrap, approach: [0, 1, 0]}

  bowl:
    parent: container
    description: A ceramic bowl; full of soup it is carried upright.
    shape: {kind: cylinder, radius: 0.075, height: 0.07}   # metres; origin at the base's centre
    mass_kg: [0.1, 1.0]
    center_of_mass_m: [0.0, 0.0, 0.03]
    fragile: true
    states:
      empty:  {max_acceleration: 4.0, allow_rotation: true, mode: lift}
      filled: {max_acceleration: 1.2, allow_rotation: false, mode: lift}
    grasps:
      - {name: rim, taxonomy: precision_disk, approach: [0, 0, -1]}
      - {name: side, taxonomy: power_disk, approach: [0, 1, 0]}
