# Pots, pans and kettles: sturdy containers, heavy and often hot when full.
classes:
  cookware:
    parent: container
    abstract: true
    description: Kitchen vessels for cooking; not breakable, heavy when full.
    mass_kg: [0.4, 5.0]
    center_of_mass_m: [0.0, 0.0, 0.05]
    fragile: false
    states:
      filled: {max_acceleration: 1.0}

  pan:
    parent: cookware
    description: A frying pan with a long handle along +x; full, it may be slid on the hob.
    shape: {kind: cylinder, radius: 0.13, height: 0.05}   # metres; origin at the base's centre
    mass_kg: [0.6, 2.5]
    center_of_mass_m: [0.06, 0.0, 0.02]
    states:
      filled: {max_acceleration: 1.2, allow_rotation: false, mode: push}
    grasps:
      - {name: handle, taxonomy: small_diameter, approach: [0, 0, -1]}

  pot:
    parent: cookware
    description: A cooking pot with two side handles.
    shape: {kind: cylinder, radius: 0.11, height: 0.15}   # metres; origin at the base's centre
    mass_kg: [0.8, 6.0]
    center_of_mass_m: [0.0, 0.0, 0.08]
    states:
      filled: {max_acceleration: 0.8}
    grasps:
      - {name: handle, taxonomy: fixed_hook, approach: [0, 0, -1]}
      - {name: side, taxonomy: power_disk, approach: [0, 1, 0]}

  kettle:
    parent: cookware
    description: A water kettle with a handle on top or at the back.
    shape: {kind: cylinder, radius: 0.08, height: 0.2}   # metres; origin at the base's centre
    mass_kg: [0.5, 2.8]
    center_of_mass_m: [0.0, 0.0, 0.08]
    grasps:
      - {name: handle, taxonomy: medium_wrap, approach: [0, 0, -1]}
