# Flat tableware: plates, trays and boards; loaded, they are kept level.
classes:
  tableware:
    parent: object
    abstract: true
    description: Flat objects food is served or prepared on.
    mass_kg: [0.1, 1.5]
    center_of_mass_m: [0.0, 0.0, 0.01]
    fragile: true
    default_state: empty
    states:
      empty:  {max_acceleration: 4.0, allow_rotation: true, mode: lift}
      loaded: {max_acceleration: 1.5, allow_rotation: false, mode: lift}

  plate:
    parent: tableware
    description: A dinner plate; hard to pick up from flat, so it is often pushed to the table edge first.
    shape: {kind: cylinder, radius: 0.13, height: 0.025}   # metres; origin at the base's centre
    mass_kg: [0.2, 1.0]
    states:
      empty:  {mode: push}
    grasps:
      - {name: rim, taxonomy: extension_type, approach: [0, 1, 0]}
      - {name: top, taxonomy: palmar, approach: [0, 0, -1]}

  tray:
    parent: tableware
    description: A serving tray; loaded, it is carried slowly and level.
    shape: {kind: box, size: [0.45, 0.32, 0.03]}   # metres; origin at the base's centre
    mass_kg: [0.3, 4.0]
    fragile: false
    states:
      empty:  {max_acceleration: 5.0}
      loaded: {max_acceleration: 1.0}
    grasps:
      - {name: rim, taxonomy: extension_type, approach: [0, 1, 0]}
      - {name: handle, taxonomy: fixed_hook, approach: [0, 0, -1]}

  cutting_board:
    parent: tableware
    description: A wooden or plastic cutting board; loaded, it is slid rather than lifted.
    shape: {kind: box, size: [0.4, 0.25, 0.02]}   # metres; origin at the base's centre
    mass_kg: [0.3, 2.5]
    fragile: false
    states:
      empty:  {max_acceleration: 5.0}
      loaded: {max_acceleration: 1.0, mode: push}
    grasps:
      - {name: edge, taxonomy: extension_type, approach: [0, 1, 0]}
