# Cutlery and utensils: light, long objects along +x, grasped at the handle end.
classes:
  cutlery:
    parent: object
    abstract: true
    description: Spoons, knives, forks and kitchen utensils.
    mass_kg: [0.01, 0.15]
    center_of_mass_m: [0.05, 0.0, 0.005]
    fragile: false
    default_state: clean
    states:
      clean: {max_acceleration: 6.0, allow_rotation: true, mode: lift}
      dirty: {max_acceleration: 5.0, allow_rotation: true, mode: lift,
              description: used; taken to the sink or dishwasher}
    grasps:
      - {name: precision, taxonomy: prismatic_2_finger, approach: [0, 0, -1]}

  spoon:
    parent: cutlery
    description: A spoon (paper, Table I); with a spoonful of liquid it is kept level.
    shape: {kind: box, size: [0.16, 0.035, 0.015]}   # metres; origin at the base's centre
    mass_kg: [0.015, 0.08]
    center_of_mass_m: [0.04, 0.0, 0.005]
    states:
      loaded: {max_acceleration: 0.8, allow_rotation: false, mode: lift,
               description: carrying a spoonful}
    grasps:
      - {name: precision, taxonomy: prismatic_2_finger, approach: [0, 0, -1]}
      - {name: handle, taxonomy: tripod_variation, approach: [0, 0, -1]}

  knife:
    parent: cutlery
    description: A table or kitchen knife; the blade makes fast motions unsafe.
    shape: {kind: box, size: [0.22, 0.02, 0.015]}   # metres; origin at the base's centre
    mass_kg: [0.03, 0.25]
    center_of_mass_m: [0.03, 0.0, 0.005]
    states:
      clean: {max_acceleration: 4.0}
      dirty: {max_acceleration: 4.0}
    grasps:
      - {name: handle, taxonomy: index_finger_extension, approach: [0, 0, -1]}
      - {name: precision, taxonomy: prismatic_2_finger, approach: [0, 0, -1]}

  fork:
    parent: cutlery
    description: A table fork.
    shape: {kind: box, size: [0.19, 0.025, 0.015]}   # metres; origin at the base's centre
    mass_kg: [0.02, 0.1]
    grasps:
      - {name: precision, taxonomy: prismatic_2_finger, approach: [0, 0, -1]}
      - {name: handle, taxonomy: index_finger_extension, approach: [0, 0, -1]}

  spatula:
    parent: cutlery
    description: A turner or kitchen spatula.
    shape: {kind: box, size: [0.3, 0.07, 0.015]}   # metres; origin at the base's centre
    mass_kg: [0.03, 0.2]
    center_of_mass_m: [0.08, 0.0, 0.005]
    grasps:
      - {name: handle, taxonomy: light_tool, approach: [0, 0, -1]}
