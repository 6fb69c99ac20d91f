# Other household objects without a liquid.
classes:
  box:
    parent: object
    description: A cardboard box; heavy and full it is slid rather than lifted.
    shape: {kind: box, size: [0.3, 0.2, 0.2]}   # metres; origin at the base's centre
    mass_kg: [0.05, 15.0]
    center_of_mass_m: [0.0, 0.0, 0.1]
    default_state: empty
    states:
      empty:  {max_acceleration: 6.0, allow_rotation: true, mode: lift}
      loaded: {max_acceleration: 2.0, allow_rotation: false, mode: push}
    grasps:
      - {name: side, taxonomy: large_diameter, approach: [0, 1, 0]}
      - {name: top, taxonomy: precision_disk, approach: [0, 0, -1]}

  book:
    parent: object
    description: A book; closed it can be handled freely, held open it is kept level.
    shape: {kind: box, size: [0.24, 0.17, 0.03]}   # metres; origin at the base's centre
    mass_kg: [0.1, 2.5]
    center_of_mass_m: [0.0, 0.0, 0.015]
    default_state: closed
    states:
      closed: {max_acceleration: 6.0, allow_rotation: true, mode: lift}
      open:   {max_acceleration: 2.0, allow_rotation: false, mode: lift}
    grasps:
      - {name: side, taxonomy: parallel_extension, approach: [0, 1, 0]}
      - {name: spine, taxonomy: large_diameter, approach: [0, 1, 0]}

  sponge:
    parent: object
    description: A kitchen sponge; wet, it drips.
    shape: {kind: box, size: [0.1, 0.07, 0.04]}   # metres; origin at the base's centre
    mass_kg: [0.005, 0.3]
    center_of_mass_m: [0.0, 0.0, 0.015]
    default_state: dry
    states:
      dry: {max_acceleration: 10.0, allow_rotation: true, mode: lift}
      wet: {max_acceleration: 4.0, allow_rotation: true, mode: lift}
    grasps:
      - {name: top, taxonomy: prismatic_4_finger, approach: [0, 0, -1]}
      - {name: side, taxonomy: power_disk, approach: [0, 1, 0]}

  remote:
    parent: object
    description: A TV remote control.
    shape: {kind: box, size: [0.18, 0.05, 0.025]}   # metres; origin at the base's centre
    mass_kg: [0.05, 0.3]
    center_of_mass_m: [0.0, 0.0, 0.01]
    fragile: false
    default_state: idle
    states:
      idle: {max_acceleration: 8.0, allow_rotation: true, mode: lift}
    grasps:
      - {name: top, taxonomy: prismatic_4_finger, approach: [0, 0, -1]}
      - {name: use, taxonomy: adducted_thumb, approach: [0, 1, 0]}
