# Office dining area (the LEGS paper's "dining area" testbed), 10 x 8 m = 80 m^2.
# Map frame: x east along the 10 m side, y north along the 8 m side, z up, floor at z = 0.
# Layout: a side counter with mugs and a coffee maker on the west wall, two dining tables with four
# chairs each in the middle, a games shelf on the north wall, a lounge corner (sofa, coffee table) in
# the east, a side cabinet on the east wall, a whiteboard on the south wall and a clock on the north wall.
# Furniture and objects face local +x; yaw turns that front towards the room. Wall items (clock,
# whiteboard) have their back (local -x face) on the wall.
# Objects stand on surfaces: pos z = furniture top (counter 0.90, dining tables 0.75, coffee table
# 0.45, cabinet 0.80), a chair seat (0.46), the sofa seat (0.45), a shelf board (0.12 / 0.54 / 0.96 /
# 1.38 / 1.80 for the 1.8 m shelf, see sim.assets.shelf_board_heights) or the floor (0).
# Driving lanes (>= 0.45 m from every footprint and wall): y = 0.8 (south), y = 3.85 (between the
# tables), y = 7.05 (north), x = 1.6 (west), x = 6.5 (east of the tables), x = 8.6 (south-east).
name: dining
description: >-
  Office dining area with two dining tables and chairs, a side counter, a games shelf, a sofa corner,
  a whiteboard and a wall clock. Distractors: the white mug among a grey mug, a blue mug and a paper cup
  on the white marble counter top; the raccoon toy and the garfield plush side by side on the sofa.
room:
  size_m: [10.0, 8.0]
  wall_height_m: 2.8
  floor: {texture: wood, color: [0.62, 0.47, 0.32]}
  walls: {texture: plaster, color: [0.9, 0.86, 0.78]}

lights:
  - {pos: [4.2, 2.3, 2.7], diffuse: [0.55, 0.5, 0.42]}                          # warm pendant, table A
  - {pos: [4.2, 5.4, 2.7], diffuse: [0.5, 0.5, 0.5]}                            # neutral pendant, table B
  - {pos: [8.6, 5.2, 2.7], diffuse: [0.34, 0.38, 0.5]}                          # cool panel, lounge
  - {pos: [1.2, 3.5, 2.5], dir: [-0.4, 0.0, -1.0], diffuse: [0.36, 0.3, 0.22]}  # under-cabinet warm strip
  - {pos: [2.8, 6.6, 2.6], dir: [0.0, 0.6, -1.0], diffuse: [0.3, 0.28, 0.25]}   # spot on the games shelf
  - {pos: [5.0, -3.0, 4.0], directional: true, dir: [0.15, 0.6, -0.75], diffuse: [0.22, 0.24, 0.28]}  # daylight

furniture:
  # West wall: side counter, front facing east.
  - {name: side counter, kind: counter, pos: [0.325, 3.5, 0.0], size_m: [0.65, 3.0, 0.9],
     surface: {texture: wood, color: [0.42, 0.3, 0.2]}}
  # North wall: games shelf, front facing south.
  - {name: games shelf, kind: shelf, pos: [2.8, 7.8, 0.0], yaw_deg: -90, size_m: [0.4, 1.6, 1.8],
     surface: {texture: wood, color: [0.78, 0.7, 0.56]}}
  # Dining table A with chairs on its south and north sides.
  - {name: dining table a, kind: table, pos: [4.2, 2.3, 0.0], size_m: [1.6, 0.9, 0.75],
     surface: {texture: wood, color: [0.72, 0.56, 0.38]}}
  - {name: chair a1, kind: chair, pos: [3.8, 1.5, 0.0], yaw_deg: 90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.2, 0.45, 0.45]}}
  - {name: chair a2, kind: chair, pos: [4.6, 1.5, 0.0], yaw_deg: 90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.2, 0.45, 0.45]}}
  - {name: chair a3, kind: chair, pos: [3.8, 3.1, 0.0], yaw_deg: -90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.2, 0.45, 0.45]}}
  - {name: chair a4, kind: chair, pos: [4.6, 3.1, 0.0], yaw_deg: -90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.2, 0.45, 0.45]}}
  # Dining table B.
  - {name: dining table b, kind: table, pos: [4.2, 5.4, 0.0], size_m: [1.6, 0.9, 0.75],
     surface: {texture: marble, color: [0.9, 0.9, 0.88]}}
  - {name: chair b1, kind: chair, pos: [3.8, 4.6, 0.0], yaw_deg: 90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.6, 0.25, 0.15]}}
  - {name: chair b2, kind: chair, pos: [4.6, 4.6, 0.0], yaw_deg: 90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.6, 0.25, 0.15]}}
  - {name: chair b3, kind: chair, pos: [3.8, 6.2, 0.0], yaw_deg: -90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.6, 0.25, 0.15]}}
  - {name: chair b4, kind: chair, pos: [4.6, 6.2, 0.0], yaw_deg: -90, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.6, 0.25, 0.15]}}
  # East: lounge corner and a side cabinet.
  - {name: sofa, kind: sofa, pos: [9.55, 5.2, 0.0], yaw_deg: 180, size_m: [0.9, 2.2, 0.85],
     surface: {texture: fabric, color: [0.3, 0.32, 0.4]}}
  - {name: coffee table, kind: table, pos: [8.2, 5.2, 0.0], size_m: [0.6, 1.1, 0.45],
     surface: {texture: wood, color: [0.35, 0.24, 0.16]}}
  - {name: side cabinet, kind: cabinet, pos: [9.75, 2.2, 0.0], yaw_deg: 180, size_m: [0.5, 1.2, 0.8],
     surface: {texture: plain, color: [0.82, 0.8, 0.74]}}

objects:
  # --- side counter (west wall, top z = 0.90, white marble top) ---
  - name: water pitcher
    descriptions: [glass jug of water, pitcher for pouring drinks, drinking water carafe]
    shape: kettle
    pos: [0.3, 2.4, 0.9]
    size_m: [0.2, 0.14, 0.26]
    color: [0.72, 0.86, 0.94]
    accent_color: [0.6, 0.75, 0.85]
  - name: white mug
    descriptions: [plain white coffee cup, white ceramic mug, cup for hot drinks]
    shape: mug
    pos: [0.3, 3.1, 0.9]
    size_m: [0.12, 0.09, 0.1]
    color: [0.96, 0.96, 0.95]
  - name: grey mug
    descriptions: [dark grey coffee cup]
    shape: mug
    pos: [0.3, 3.26, 0.9]
    size_m: [0.12, 0.09, 0.1]
    color: [0.35, 0.36, 0.38]
  - name: blue mug
    descriptions: [blue ceramic cup]
    shape: mug
    pos: [0.3, 2.94, 0.9]
    size_m: [0.12, 0.09, 0.1]
    color: [0.15, 0.3, 0.7]
    accent_color: [0.9, 0.9, 0.9]
  - name: paper cup
    descriptions: [disposable coffee cup]
    shape: cylinder
    pos: [0.3, 3.42, 0.9]
    size_m: [0.08, 0.08, 0.11]
    color: [0.92, 0.88, 0.8]
    accent_color: [0.15, 0.15, 0.15]
    label: CAFE
  - name: coffee machine
    descriptions: [drip coffee maker]
    shape: appliance
    style: coffee_maker
    pos: [0.32, 4.3, 0.9]
    size_m: [0.28, 0.22, 0.38]
    color: [0.12, 0.12, 0.13]
    accent_color: [0.6, 0.6, 0.62]
    label: BREW
  # --- dining table A (top z = 0.75) ---
  - name: napkin holder
    descriptions: [holder with paper napkins, serviette dispenser, napkins for the table]
    shape: box
    pos: [4.15, 2.3, 0.75]
    size_m: [0.06, 0.16, 0.12]
    color: [0.97, 0.97, 0.97]
    accent_color: [0.7, 0.7, 0.72]
    pattern: stripes
  - name: salt shaker
    descriptions: [small salt dispenser, seasoning shaker, table salt]
    shape: cylinder
    pos: [4.4, 2.35, 0.75]
    size_m: [0.04, 0.04, 0.09]
    color: [0.95, 0.95, 0.96]
    accent_color: [0.75, 0.76, 0.78]
    label: SALT
  - name: fruit bowl
    descriptions: [bowl of oranges]
    shape: fruit_pile
    pos: [3.75, 2.3, 0.75]
    size_m: [0.26, 0.26, 0.12]
    color: [0.95, 0.55, 0.1]
  # --- dining table B (top z = 0.75, white marble) ---
  - name: pizza box
    descriptions: [cardboard pizza delivery box, flat box for takeaway pizza, food packaging]
    shape: box
    pos: [3.8, 5.4, 0.75]
    size_m: [0.4, 0.4, 0.05]
    color: [0.78, 0.62, 0.42]
    accent_color: [0.8, 0.15, 0.1]
    label: HOT PIZZA
  - name: laptop
    descriptions: [open notebook computer, portable computer, laptop with a screen and keyboard]
    shape: laptop
    pos: [4.65, 5.32, 0.75]
    yaw_deg: -90
    size_m: [0.24, 0.33, 0.22]
    color: [0.72, 0.73, 0.76]
  # --- chair b3 (seat z = 0.46) ---
  - name: volleyball
    descriptions: [ball for beach sports, volley ball, sports equipment]
    shape: sphere
    pos: [3.8, 6.18, 0.46]
    size_m: [0.21, 0.21, 0.21]
    color: [0.96, 0.9, 0.3]
    accent_color: [0.15, 0.3, 0.75]
    pattern: stripes
  # --- games shelf (north wall, boards 0.12 / 0.54 / 0.96 / 1.38 / 1.80) ---
  - name: board game box
    descriptions: [boxed family board game, tabletop game, game for game night]
    shape: box
    pos: [2.4, 7.8, 0.96]
    yaw_deg: -90
    size_m: [0.3, 0.3, 0.08]
    color: [0.15, 0.45, 0.75]
    accent_color: [0.98, 0.8, 0.2]
    label: CITY BUILDERS
  - name: card game box
    descriptions: [small boxed card game]
    shape: box
    pos: [3.1, 7.8, 0.96]
    yaw_deg: -90
    size_m: [0.1, 0.15, 0.06]
    color: [0.7, 0.15, 0.2]
    label: CARDS
  - name: cookbooks
    descriptions: [stack of cookbooks]
    shape: book_stack
    pos: [2.6, 7.8, 1.38]
    yaw_deg: -90
    size_m: [0.24, 0.3, 0.16]
    color: [0.55, 0.2, 0.15]
    label: RECIPES
  - name: storage basket
    descriptions: [woven storage basket]
    shape: box
    pos: [2.8, 7.8, 0.12]
    yaw_deg: -90
    size_m: [0.3, 0.4, 0.25]
    color: [0.7, 0.55, 0.35]
    pattern: fabric
  # --- sofa (seat z = 0.45) and coffee table (top z = 0.45) ---
  - name: raccoon toy
    descriptions: [stuffed raccoon, grey plush animal with a ringed tail, soft toy]
    shape: plush
    pos: [9.45, 4.95, 0.45]
    yaw_deg: 180
    size_m: [0.22, 0.2, 0.3]
    color: [0.55, 0.55, 0.56]
    accent_color: [0.12, 0.12, 0.13]
  - name: garfield plush
    descriptions: [stuffed orange cartoon cat, orange tabby cat toy, soft toy]
    shape: plush
    pos: [9.45, 5.42, 0.45]
    yaw_deg: 180
    size_m: [0.22, 0.2, 0.3]
    color: [0.96, 0.55, 0.1]
    accent_color: [0.3, 0.15, 0.05]
    pattern: stripes
  - name: tissue box
    descriptions: [box of facial tissues, paper tissues, kleenex box]
    shape: box
    pos: [8.2, 5.0, 0.45]
    size_m: [0.12, 0.24, 0.1]
    color: [0.55, 0.78, 0.92]
    accent_color: [0.98, 0.98, 0.98]
    pattern: dots
    label: SOFT TISSUES
  # --- side cabinet (east wall, top z = 0.80) ---
  - name: snack jar
    descriptions: [jar of cookies]
    shape: jar
    pos: [9.75, 2.0, 0.8]
    size_m: [0.14, 0.14, 0.2]
    color: [0.85, 0.75, 0.55]
    accent_color: [0.2, 0.35, 0.2]
    label: COOKIES
  # --- floor ---
  - name: potted plant
    descriptions: [house plant in a pot, green leafy plant, indoor decoration]
    shape: plant
    pos: [9.5, 0.55, 0.0]
    size_m: [0.5, 0.5, 1.1]
    color: [0.2, 0.5, 0.22]
    accent_color: [0.92, 0.92, 0.9]
  - name: wet floor sign
    descriptions: [yellow caution sign, slippery floor warning, a-frame safety sign]
    shape: sign
    pos: [0.95, 6.0, 0.0]
    yaw_deg: 0
    size_m: [0.3, 0.3, 0.62]
    color: [0.98, 0.82, 0.05]
    accent_color: [0.05, 0.05, 0.05]
    label: CAUTION WET FLOOR
  # --- walls ---
  - name: wall clock
    descriptions: [round clock on the wall, analog clock, clock showing the time]
    shape: clock
    pos: [5.6, 7.975, 1.85]
    yaw_deg: -90
    size_m: [0.05, 0.36, 0.36]
    color: [0.1, 0.1, 0.1]
    accent_color: [0.97, 0.97, 0.95]
  - name: whiteboard
    descriptions: [white marker board, dry-erase board on the wall, board for notes]
    shape: board
    pos: [4.2, 0.025, 0.9]
    yaw_deg: 90
    size_m: [0.05, 1.8, 1.1]
    color: [0.97, 0.97, 0.97]
    label: "Lunch & Learn\nThursday 12:00"

robot_start: {x: 1.6, y: 0.8, yaw_deg: 0}

default_traversal: default
traversals:
  default:
    description: >-
      Straight lines along the south and middle lanes with the torso down, a figure-8 around the two
      dining tables (with a detour past the sofa), then a loop around the room with the torso up.
    passes:
      - torso_m: 0.0
        waypoints: [[1.6, 0.8], [8.6, 0.8], [8.6, 3.85], [1.6, 3.85]]
      - torso_m: 0.0
        waypoints: [[1.6, 3.85], [6.5, 3.85], [6.5, 0.8], [1.6, 0.8], [1.6, 3.85], [6.5, 3.85], [6.5, 7.05],
                    [9.2, 7.05], [6.5, 7.05], [1.6, 7.05], [1.6, 3.85]]
      - torso_m: 0.35
        closed: true
        waypoints: [[1.6, 3.85], [1.6, 0.8], [8.6, 0.8], [8.6, 3.85], [6.5, 3.85], [6.5, 7.05], [1.6, 7.05]]
  lines:
    description: Back-and-forth lines along the south, middle and north lanes, torso down.
    passes:
      - torso_m: 0.0
        waypoints: [[1.6, 0.8], [8.6, 0.8], [8.6, 3.85], [1.6, 3.85], [1.6, 7.05], [9.2, 7.05]]
  loop:
    description: One loop around the dining tables and past the lounge at mid torso height.
    passes:
      - torso_m: 0.2
        closed: true
        waypoints: [[1.6, 0.8], [8.6, 0.8], [8.6, 3.85], [6.5, 3.85], [6.5, 7.05], [1.6, 7.05]]
