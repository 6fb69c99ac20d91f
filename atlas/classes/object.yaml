# Root of the Atlas hierarchy. Every class that names no parent extends `object`.
# Units: mass kg, lengths m, accelerations m/s^2. Object frame: z up; for objects
# with a handle the handle points along +x. A grasp's `approach` is the direction
# the hand moves in while approaching, e.g. [0, 0, -1] = from above.
classes:
  object:
    abstract: true
    description: Any handled household object; the defaults every class inherits.
    mass_kg: [0.01, 20.0]
    center_of_mass_m: [0.0, 0.0, 0.0]
    fragile: false
    holds_liquid: false
    prior_weight: 3
    grasps: []
