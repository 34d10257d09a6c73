# Office kitchen (the LEGS paper's "office kitchen" testbed), 11 x 7 m = 77 m^2.
# Map frame: x east along the 11 m side, y north along the 7 m side, z up, floor at z = 0.
# Layout: sink counter on the west wall, appliance counter on the north wall with the fridge and a tall
# shelf beside it, a kitchen island in the middle, a dining table with four chairs in the east half.
# Furniture and objects face local +x; yaw turns that front towards the room.
# Objects stand on surfaces: pos z = furniture pos z + its top (counters 0.90, island 0.92,
# table 0.75, shelf boards 0.12 / 0.565 / 1.01 / 1.455 / 1.90 for the 1.9 m shelf) or the floor (0);
# wall items (notice board, clock) hang with their back (local -x face) on a wall.
name: kitchen
description: >-
  Office kitchen with an appliance counter, a sink counter, a fridge, a tall shelf, an island and a
  dining table. Distractors: two cleaning sprays side by side, a red mug next to the kettle, a white
  paper towel roll on the white marble counter top.
room:
  size_m: [11.0, 7.0]
  wall_height_m: 2.7
  floor: {texture: tiles, color: [0.72, 0.7, 0.66]}
  walls: {texture: brick, color: [0.78, 0.74, 0.68]}   # painted brick

lights:
  - {pos: [2.5, 3.5, 2.6], diffuse: [0.55, 0.5, 0.42]}          # warm ceiling panel over the sink side
  - {pos: [5.5, 3.6, 2.6], diffuse: [0.5, 0.5, 0.5]}            # neutral panel over the island
  - {pos: [8.8, 3.0, 2.6], diffuse: [0.38, 0.42, 0.52]}         # cool panel over the table
  - {pos: [3.5, 6.2, 2.2], diffuse: [0.3, 0.26, 0.18]}          # dim warm strip over the appliance counter
  - {pos: [0.9, 3.0, 2.2], dir: [-0.3, 0.0, -1.0], diffuse: [0.25, 0.25, 0.22]}  # over the sink
  - {pos: [6.0, -2.0, 4.0], directional: true, dir: [-0.2, 0.6, -0.75], diffuse: [0.22, 0.23, 0.27]}  # daylight

furniture:
  # West wall: sink counter, front facing east (+x).
  - {name: sink counter, kind: counter, pos: [0.325, 3.0, 0.0], size_m: [0.65, 4.0, 0.9],
     surface: {texture: wood, color: [0.62, 0.5, 0.36]}}
  # North wall: appliance counter, front facing south (yaw -90: local +x -> world -y).
  - {name: appliance counter, kind: counter, pos: [3.5, 6.675, 0.0], yaw_deg: -90, size_m: [0.65, 5.0, 0.9],
     surface: {texture: plain, color: [0.3, 0.38, 0.46]}}
  - {name: fridge, kind: fridge, pos: [6.6, 6.625, 0.0], yaw_deg: -90, size_m: [0.75, 0.8, 1.85],
     surface: {texture: metal, color: [0.8, 0.81, 0.83]}}
  - {name: tall shelf, kind: shelf, pos: [8.0, 6.8, 0.0], yaw_deg: -90, size_m: [0.4, 1.2, 1.9],
     surface: {texture: wood, color: [0.45, 0.3, 0.18]}}
  # Kitchen island, long side along x, front facing north.
  - {name: island, kind: island, pos: [4.0, 3.6, 0.0], yaw_deg: 90, size_m: [1.0, 2.4, 0.92],
     surface: {texture: stripes, color: [0.2, 0.22, 0.25]}}
  # Dining table with four chairs facing it.
  - {name: dining table, kind: table, pos: [8.8, 2.6, 0.0], size_m: [1.6, 0.9, 0.75],
     surface: {texture: wood, color: [0.7, 0.55, 0.38]}}
  - {name: chair sw, kind: chair, pos: [8.4, 1.85, 0.0], yaw_deg: 90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.55, 0.15, 0.12]}}
  - {name: chair se, kind: chair, pos: [9.2, 1.85, 0.0], yaw_deg: 90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.55, 0.15, 0.12]}}
  - {name: chair nw, kind: chair, pos: [8.4, 3.35, 0.0], yaw_deg: -90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.15, 0.3, 0.5]}}
  - {name: chair ne, kind: chair, pos: [9.2, 3.35, 0.0], yaw_deg: -90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.15, 0.3, 0.5]}}

objects:
  # --- sink counter (west wall, top z = 0.90, front faces +x) ---
  - name: stain remover spray
    descriptions: [spray bottle of stain remover, laundry stain treatment, cleaning spray for stains]
    shape: spray_bottle
    pos: [0.35, 1.6, 0.9]
    size_m: [0.12, 0.08, 0.27]
    color: [0.95, 0.45, 0.1]
    accent_color: [0.1, 0.1, 0.12]
    label: STAIN OUT
  - name: glass cleaner spray
    descriptions: [spray bottle of window cleaner, blue glass cleaning spray, cleaner for windows and mirrors]
    shape: spray_bottle
    pos: [0.35, 1.72, 0.9]
    size_m: [0.12, 0.08, 0.27]
    color: [0.2, 0.55, 0.9]
    accent_color: [0.92, 0.92, 0.92]
    label: CLEAR VIEW
  - name: dish soap
    descriptions: [bottle of dishwashing liquid, washing-up liquid, soap for washing dishes]
    shape: bottle
    pos: [0.3, 3.0, 0.9]
    size_m: [0.06, 0.08, 0.22]
    color: [0.3, 0.75, 0.25]
    accent_color: [0.95, 0.95, 0.95]
    label: SUDS
  - name: paper towel roll
    descriptions: [roll of kitchen paper, paper towels on a roll, absorbent paper for spills]
    shape: roll
    pos: [0.32, 4.3, 0.9]
    size_m: [0.13, 0.13, 0.28]
    color: [0.97, 0.97, 0.96]
    accent_color: [0.6, 0.6, 0.62]
  # --- appliance counter (north wall, top z = 0.90, front faces -y) ---
  - name: coffee maker
    descriptions: [drip coffee machine, machine that brews coffee, coffee brewer]
    shape: appliance
    style: coffee_maker
    pos: [1.6, 6.72, 0.9]
    yaw_deg: -90
    size_m: [0.3, 0.25, 0.38]
    color: [0.12, 0.12, 0.13]
    accent_color: [0.7, 0.7, 0.72]
  - name: kettle
    descriptions: [electric kettle, water boiler for tea, stainless steel kettle]
    shape: kettle
    pos: [2.5, 6.7, 0.9]
    yaw_deg: -90
    size_m: [0.36, 0.25, 0.25]
    color: [0.75, 0.76, 0.78]
    accent_color: [0.1, 0.1, 0.1]
  - name: red mug
    descriptions: [red coffee cup, red ceramic mug, cup for hot drinks]
    shape: mug
    pos: [2.72, 6.6, 0.9]
    yaw_deg: -90
    size_m: [0.12, 0.085, 0.1]
    color: [0.8, 0.08, 0.08]
  - name: toaster
    descriptions: [bread toaster, two-slice toaster, appliance for toasting bread]
    shape: appliance
    style: toaster
    pos: [3.6, 6.7, 0.9]
    yaw_deg: -90
    size_m: [0.18, 0.3, 0.2]
    color: [0.85, 0.2, 0.15]
    accent_color: [0.15, 0.15, 0.15]
  - name: microwave
    descriptions: [microwave oven, appliance for reheating food, countertop microwave]
    shape: appliance
    style: microwave
    pos: [5.2, 6.72, 0.9]
    yaw_deg: -90
    size_m: [0.38, 0.5, 0.3]
    color: [0.9, 0.9, 0.9]
    accent_color: [0.1, 0.1, 0.12]
  # --- tall shelf (north wall, boards at 0.565 / 1.01 / 1.455, front faces -y) ---
  - name: cereal box
    descriptions: [box of breakfast cereal, cornflakes box, breakfast food]
    shape: box
    pos: [7.75, 6.82, 1.455]
    yaw_deg: -90
    size_m: [0.07, 0.2, 0.3]
    color: [0.95, 0.75, 0.1]
    accent_color: [0.8, 0.1, 0.1]
    label: CRUNCHY O'S
  - name: first aid kit
    descriptions: [medical kit, first aid box with a red cross, emergency bandages]
    shape: box
    pos: [8.3, 6.8, 1.01]
    yaw_deg: -90
    size_m: [0.12, 0.3, 0.2]
    color: [0.1, 0.6, 0.25]
    accent_color: [0.97, 0.97, 0.97]
    label: FIRST AID
  # --- island (top z = 0.92) ---
  - name: bananas
    descriptions: [bunch of bananas, yellow fruit, ripe bananas]
    shape: bananas
    pos: [3.4, 3.7, 0.92]
    yaw_deg: 20
    size_m: [0.25, 0.18, 0.09]
    color: [0.95, 0.85, 0.2]
    accent_color: [0.35, 0.25, 0.1]
  - name: water bottle
    descriptions: [plastic bottle of water, drinking water, bottled mineral water]
    shape: bottle
    pos: [4.6, 3.5, 0.92]
    size_m: [0.07, 0.07, 0.24]
    color: [0.55, 0.75, 0.95]
    accent_color: [0.1, 0.3, 0.8]
    label: AQUA
  # --- floor ---
  - name: trash can
    descriptions: [garbage bin, waste basket, rubbish bin with a lid]
    shape: cylinder
    pos: [0.3, 0.55, 0.0]
    size_m: [0.38, 0.38, 0.65]
    color: [0.35, 0.36, 0.38]
    pattern: metal
  - name: fire extinguisher
    descriptions: [red fire extinguisher, fire safety equipment, extinguisher for emergencies]
    shape: bottle
    pos: [10.85, 5.2, 0.0]
    yaw_deg: 180
    size_m: [0.18, 0.18, 0.6]
    color: [0.8, 0.05, 0.05]
    accent_color: [0.1, 0.1, 0.1]
    label: FIRE
  # --- not queried: clutter and wall items (back on the wall) ---
  - name: potted plant
    descriptions: [houseplant in a pot]
    shape: plant
    pos: [8.8, 2.6, 0.75]
    size_m: [0.3, 0.3, 0.45]
    color: [0.2, 0.55, 0.2]
    accent_color: [0.6, 0.35, 0.2]
  - name: blue mug
    descriptions: [blue coffee cup]
    shape: mug
    pos: [9.3, 2.45, 0.75]
    yaw_deg: 40
    size_m: [0.12, 0.085, 0.1]
    color: [0.15, 0.3, 0.75]

  - name: notice board
    descriptions: [whiteboard with kitchen rules]
    shape: board
    pos: [5.5, 0.025, 1.0]
    yaw_deg: 90
    size_m: [0.05, 1.6, 1.0]
    color: [0.97, 0.97, 0.97]
    label: "Kitchen rules\nPlease rinse your mug"
  - name: wall clock
    descriptions: [round clock on the wall]
    shape: clock
    pos: [10.975, 2.6, 1.75]
    yaw_deg: 180
    size_m: [0.05, 0.34, 0.34]
    color: [0.12, 0.12, 0.12]
    accent_color: [0.97, 0.97, 0.95]

robot_start: {x: 6.5, y: 3.6, yaw_deg: 180}

default_traversal: default
traversals:
  default:
    description: >-
      A loop around the island with the torso down, then a figure-8 (west loop around the island,
      east loop around the dining table) with the torso up.
    passes:
      - torso_m: 0.0
        closed: true
        waypoints: [[6.1, 2.2], [6.1, 5.0], [1.9, 5.0], [1.9, 2.2]]
      - torso_m: 0.35
        waypoints: [[6.9, 3.5], [6.2, 5.1], [3.0, 5.2], [1.8, 3.6], [3.0, 2.1], [6.2, 2.0], [6.9, 3.5],
                    [7.5, 5.0], [8.8, 5.1], [10.3, 4.2], [10.3, 1.0], [8.8, 0.9], [7.4, 1.4], [6.9, 3.5]]
  lines:
    description: Straight lines along the room with turns at the ends, torso down, then torso up.
    passes:
      - torso_m: 0.0
        waypoints: [[1.2, 1.0], [10.3, 1.0], [10.3, 5.3], [1.3, 5.3]]
      - torso_m: 0.35
        waypoints: [[1.3, 4.6], [1.3, 2.2], [7.3, 2.2], [7.3, 4.6], [10.2, 4.6]]
  loop:
    description: One loop along the walls at mid torso height.
    passes:
      - torso_m: 0.2
        closed: true
        waypoints: [[1.2, 1.0], [10.3, 1.0], [10.3, 5.5], [1.3, 5.6]]
