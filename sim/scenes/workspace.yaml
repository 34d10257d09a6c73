# Office workspace (the LEGS paper's "workspace" testbed), 10 x 8 m = 80 m^2.
# Map frame: x east along the 10 m side, y north along the 8 m side, z up, floor at z = 0.
# Layout: two rows of two desks in the middle (users sit north of each desk, facing south), book shelves
# on the west wall, a workbench and a tool cabinet on the north wall, a white printer on a white
# cabinet on the south wall, a meeting table with four chairs and a whiteboard in the east.
# Furniture and objects face local +x; yaw turns that front towards the room. Wall items (clock,
# whiteboard) have their back (local -x face) on the wall.
# Objects stand on surfaces: pos z = furniture top (desks and meeting table 0.75, workbench 0.90,
# printer cabinet 0.75), a shelf board (0.12 / 0.54 / 0.96 / 1.38 / 1.80 for the 1.8 m shelves, see
# sim.assets.shelf_board_heights) or the floor (0).
# Driving lanes (>= 0.45 m from every footprint and wall): y = 1.0 (south), y = 3.95 (between the desk
# rows), y = 6.65 (north), x = 1.5 (west), x = 7.0 (east of the desks), y = 2.5 (south of the
# meeting table, x 7.0 - 9.3).
name: workspace
description: >-
  Office workspace with desks (monitor, keyboard, desk lamp, laptop), book shelves, a workbench with
  hand tools and protective gear, a printer and a meeting corner. Distractors: the headphones next to
  the hearing protection earmuffs on the workbench; the white printer on a white cabinet.
room:
  size_m: [10.0, 8.0]
  wall_height_m: 2.7
  floor: {texture: carpet, color: [0.42, 0.45, 0.5]}
  walls: {texture: plaster, color: [0.88, 0.89, 0.9]}
  ceiling: {texture: tiles, color: [0.9, 0.9, 0.88]}

lights:
  - {pos: [3.4, 2.2, 2.6], diffuse: [0.52, 0.52, 0.55]}                          # cool panel, desk row A
  - {pos: [3.4, 5.0, 2.6], diffuse: [0.5, 0.48, 0.44]}                           # neutral panel, desk row B
  - {pos: [6.2, 6.9, 2.4], dir: [0.0, 0.4, -1.0], diffuse: [0.55, 0.52, 0.45]}   # bright task light, workbench
  - {pos: [8.7, 4.0, 2.6], diffuse: [0.4, 0.36, 0.3]}                            # warm pendant, meeting table
  - {pos: [1.2, 3.2, 2.4], dir: [-0.5, 0.0, -1.0], diffuse: [0.28, 0.28, 0.3]}   # wall washer on the shelves
  - {pos: [8.5, 1.2, 2.5], diffuse: [0.25, 0.27, 0.32]}                          # dim panel by the printer
  - {pos: [12.0, 2.0, 4.0], directional: true, dir: [-0.6, 0.3, -0.75], diffuse: [0.2, 0.22, 0.26]}  # daylight

furniture:
  # West wall: two book shelves, fronts facing east.
  - {name: book shelf south, kind: shelf, pos: [0.2, 2.3, 0.0], size_m: [0.4, 1.6, 1.8],
     surface: {texture: wood, color: [0.6, 0.45, 0.3]}}
  - {name: book shelf north, kind: shelf, pos: [0.2, 4.2, 0.0], size_m: [0.4, 1.6, 1.8],
     surface: {texture: wood, color: [0.6, 0.45, 0.3]}}
  - {name: filing cabinet, kind: cabinet, pos: [1.1, 7.75, 0.0], yaw_deg: -90, size_m: [0.5, 1.2, 1.0],
     surface: {texture: metal, color: [0.55, 0.57, 0.6]}}
  # Desk row A (users sit north of the desks, facing south).
  - {name: desk a1, kind: desk, pos: [3.4, 2.2, 0.0], yaw_deg: 90, size_m: [0.8, 1.6, 0.75],
     surface: {texture: wood, color: [0.82, 0.72, 0.58]}}
  - {name: desk a2, kind: desk, pos: [5.0, 2.2, 0.0], yaw_deg: 90, size_m: [0.8, 1.6, 0.75],
     surface: {texture: wood, color: [0.82, 0.72, 0.58]}}
  - {name: office chair a1, kind: chair, pos: [3.4, 3.05, 0.0], yaw_deg: -90, size_m: [0.5, 0.5, 0.95],
     surface: {texture: fabric, color: [0.12, 0.12, 0.14]}}
  - {name: office chair a2, kind: chair, pos: [5.0, 3.05, 0.0], yaw_deg: -90, size_m: [0.5, 0.5, 0.95],
     surface: {texture: fabric, color: [0.12, 0.12, 0.14]}}
  # Desk row B.
  - {name: desk b1, kind: desk, pos: [3.4, 5.0, 0.0], yaw_deg: 90, size_m: [0.8, 1.6, 0.75],
     surface: {texture: plain, color: [0.93, 0.93, 0.92]}}
  - {name: desk b2, kind: desk, pos: [5.0, 5.0, 0.0], yaw_deg: 90, size_m: [0.8, 1.6, 0.75],
     surface: {texture: plain, color: [0.93, 0.93, 0.92]}}
  - {name: office chair b1, kind: chair, pos: [3.4, 5.85, 0.0], yaw_deg: -90, size_m: [0.5, 0.5, 0.95],
     surface: {texture: fabric, color: [0.15, 0.3, 0.55]}}
  - {name: office chair b2, kind: chair, pos: [5.0, 5.85, 0.0], yaw_deg: -90, size_m: [0.5, 0.5, 0.95],
     surface: {texture: fabric, color: [0.15, 0.3, 0.55]}}
  # North wall: workbench and tool cabinet, fronts facing south.
  - {name: workbench, kind: table, pos: [6.2, 7.6, 0.0], yaw_deg: -90, size_m: [0.8, 2.0, 0.9],
     surface: {texture: wood, color: [0.7, 0.55, 0.35]}}
  - {name: tool cabinet, kind: cabinet, pos: [8.0, 7.75, 0.0], yaw_deg: -90, size_m: [0.5, 1.0, 1.0],
     surface: {texture: metal, color: [0.75, 0.12, 0.1]}}
  # South wall: printer cabinet, front facing north.
  - {name: printer cabinet, kind: cabinet, pos: [8.5, 0.25, 0.0], yaw_deg: 90, size_m: [0.5, 1.0, 0.75],
     surface: {texture: plain, color: [0.94, 0.94, 0.93]}}
  # East: meeting table with two chairs on each long side.
  - {name: meeting table, kind: table, pos: [8.7, 4.0, 0.0], size_m: [1.0, 1.8, 0.75],
     surface: {texture: wood, color: [0.4, 0.28, 0.18]}}
  - {name: meeting chair w1, kind: chair, pos: [7.95, 3.55, 0.0], size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.5, 0.52, 0.2]}}
  - {name: meeting chair w2, kind: chair, pos: [7.95, 4.45, 0.0], size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.5, 0.52, 0.2]}}
  - {name: meeting chair e1, kind: chair, pos: [9.45, 3.55, 0.0], yaw_deg: 180, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.5, 0.52, 0.2]}}
  - {name: meeting chair e2, kind: chair, pos: [9.45, 4.45, 0.0], yaw_deg: 180, size_m: [0.45, 0.45, 0.9],
     surface: {texture: fabric, color: [0.5, 0.52, 0.2]}}

objects:
  # --- desk a1 (top z = 0.75): monitor, keyboard, lamp, sticky notes ---
  - name: computer monitor
    descriptions: [flat screen display, computer screen on a stand, pc monitor]
    shape: monitor
    pos: [3.4, 2.0, 0.75]
    yaw_deg: 90
    size_m: [0.2, 0.55, 0.45]
    color: [0.1, 0.1, 0.11]
    accent_color: [0.2, 0.4, 0.7]
    label: VIEWPRO
  - name: keyboard
    descriptions: [computer keyboard, typing keyboard with keys, pc input device]
    shape: keyboard
    pos: [3.4, 2.35, 0.75]
    yaw_deg: 90
    size_m: [0.15, 0.45, 0.03]
    color: [0.15, 0.15, 0.16]
    accent_color: [0.85, 0.85, 0.86]
  - name: desk lamp
    descriptions: [adjustable reading lamp, desk light with an arm, lamp for the desk]
    shape: lamp
    pos: [2.85, 2.1, 0.75]
    yaw_deg: 90
    size_m: [0.3, 0.16, 0.45]
    color: [0.2, 0.2, 0.22]
    accent_color: [0.9, 0.55, 0.1]
  - name: sticky notes
    descriptions: [pad of yellow sticky notes, post-it notes, self-adhesive note pad]
    shape: box
    pos: [3.9, 2.35, 0.75]
    yaw_deg: 90
    size_m: [0.076, 0.076, 0.03]
    color: [0.98, 0.92, 0.25]
    pattern: stripes
    accent_color: [0.95, 0.88, 0.2]
  # --- desk a2: laptop, stapler, tape dispenser, thermos ---
  - name: laptop
    descriptions: [open notebook computer]
    shape: laptop
    pos: [5.0, 2.2, 0.75]
    yaw_deg: 90
    size_m: [0.24, 0.33, 0.22]
    color: [0.25, 0.26, 0.28]
  - name: stapler
    descriptions: [desk stapler, office stapling tool, device for stapling paper]
    shape: box
    pos: [4.6, 2.35, 0.75]
    size_m: [0.16, 0.045, 0.06]
    color: [0.7, 0.1, 0.1]
    accent_color: [0.15, 0.15, 0.15]
    label: STAPLER
  - name: tape dispenser
    descriptions: [sticky tape dispenser, desk tape holder, roll of clear tape in a holder]
    shape: box
    pos: [4.55, 2.05, 0.75]
    size_m: [0.14, 0.055, 0.07]
    color: [0.12, 0.12, 0.14]
    accent_color: [0.85, 0.85, 0.85]
    label: TAPE
  - name: thermos
    descriptions: [insulated steel bottle, vacuum flask, thermos for hot drinks]
    shape: cylinder
    pos: [5.5, 2.3, 0.75]
    size_m: [0.08, 0.08, 0.26]
    color: [0.7, 0.72, 0.75]
    accent_color: [0.1, 0.1, 0.1]
    pattern: metal
  # --- desk b1 / b2 ---
  - name: desk plant
    descriptions: [small succulent in a pot]
    shape: plant
    pos: [2.95, 4.9, 0.75]
    size_m: [0.15, 0.15, 0.25]
    color: [0.3, 0.55, 0.3]
  - name: coffee mug
    descriptions: [red coffee mug]
    shape: mug
    pos: [3.75, 5.15, 0.75]
    yaw_deg: 90
    size_m: [0.12, 0.09, 0.1]
    color: [0.75, 0.15, 0.12]
  - name: notepad
    descriptions: [lined paper notepad]
    shape: box
    pos: [3.4, 5.1, 0.75]
    yaw_deg: 90
    size_m: [0.21, 0.15, 0.01]
    color: [0.97, 0.97, 0.95]
    pattern: stripes
    accent_color: [0.6, 0.7, 0.9]
  - name: pen cup
    descriptions: [cup of pens]
    shape: cylinder
    pos: [4.7, 4.85, 0.75]
    size_m: [0.08, 0.08, 0.11]
    color: [0.2, 0.2, 0.22]
  - name: desk phone
    descriptions: [office telephone]
    shape: box
    pos: [5.3, 4.85, 0.75]
    size_m: [0.18, 0.2, 0.07]
    color: [0.18, 0.18, 0.2]
    pattern: checker
    accent_color: [0.3, 0.3, 0.32]
  # --- workbench (north wall, top z = 0.90): tools and protective gear ---
  - name: screwdriver
    descriptions: [flat-head screwdriver, hand tool for screws, tool with a handle and a metal shaft]
    shape: tool
    style: screwdriver
    pos: [5.5, 7.45, 0.9]
    size_m: [0.2, 0.03, 0.03]
    color: [0.95, 0.75, 0.1]
    accent_color: [0.1, 0.1, 0.1]
  - name: scissors
    descriptions: [pair of scissors, cutting tool with two blades, shears for paper]
    shape: tool
    style: scissors
    pos: [5.85, 7.45, 0.9]
    size_m: [0.2, 0.08, 0.015]
    color: [0.1, 0.35, 0.8]
  - name: safety goggles
    descriptions: [protective eye goggles, clear safety glasses, eye protection for the workshop]
    shape: goggles
    pos: [6.2, 7.45, 0.9]
    yaw_deg: -90
    size_m: [0.1, 0.18, 0.07]
    color: [0.1, 0.1, 0.1]
    accent_color: [0.75, 0.88, 0.95]
  - name: hearing protection earmuffs
    descriptions: [ear defenders, protective earmuffs against noise, hearing protection]
    shape: earmuffs
    pos: [6.55, 7.5, 0.9]
    yaw_deg: -90
    size_m: [0.12, 0.2, 0.2]
    color: [0.9, 0.75, 0.1]
    accent_color: [0.1, 0.1, 0.1]
  - name: headphones
    descriptions: [over-ear headphones, headset for music, audio headphones]
    shape: earmuffs
    pos: [6.85, 7.5, 0.9]
    yaw_deg: -90
    size_m: [0.1, 0.19, 0.19]
    color: [0.12, 0.12, 0.13]
    accent_color: [0.7, 0.7, 0.72]
  - name: toolbox
    descriptions: [red metal toolbox]
    shape: box
    pos: [5.6, 7.8, 0.9]
    yaw_deg: -90
    size_m: [0.2, 0.45, 0.2]
    color: [0.8, 0.12, 0.1]
    accent_color: [0.15, 0.15, 0.15]
    label: TOOLS
  # --- printer cabinet (south wall, top z = 0.75, white) ---
  - name: printer
    descriptions: [office laser printer, white printer with a paper tray, printing machine]
    shape: appliance
    style: printer
    pos: [8.5, 0.25, 0.75]
    yaw_deg: 90
    size_m: [0.4, 0.45, 0.25]
    color: [0.93, 0.93, 0.92]
    accent_color: [0.2, 0.22, 0.25]
    label: PRINT
  # --- book shelves (west wall, boards 0.12 / 0.54 / 0.96 / 1.38 / 1.80) ---
  - name: stack of books
    descriptions: [pile of books, several hardcover books stacked, books for reading]
    shape: book_stack
    pos: [0.22, 2.0, 1.38]
    size_m: [0.22, 0.3, 0.2]
    color: [0.2, 0.35, 0.6]
    accent_color: [0.75, 0.2, 0.15]
    label: ROBOTICS
  - name: binders
    descriptions: [row of ring binders]
    shape: box
    pos: [0.2, 2.6, 0.96]
    size_m: [0.28, 0.35, 0.3]
    color: [0.15, 0.4, 0.7]
    accent_color: [0.92, 0.92, 0.92]
    pattern: stripes
    label: "2024"
  - name: magazine files
    descriptions: [cardboard magazine files]
    shape: box
    pos: [0.2, 4.2, 0.54]
    size_m: [0.3, 0.3, 0.32]
    color: [0.85, 0.8, 0.7]
    label: ARCHIVE
  - name: globe
    descriptions: [world globe]
    shape: sphere
    pos: [0.2, 4.4, 1.8]
    size_m: [0.28, 0.28, 0.28]
    color: [0.2, 0.45, 0.8]
    accent_color: [0.35, 0.65, 0.3]
    pattern: dots
  - name: storage boxes
    descriptions: [grey storage boxes]
    shape: box
    pos: [0.2, 3.9, 0.12]
    size_m: [0.35, 0.5, 0.3]
    color: [0.5, 0.52, 0.55]
    pattern: checker
    accent_color: [0.45, 0.47, 0.5]
  # --- meeting table (top z = 0.75) ---
  - name: conference phone
    descriptions: [speakerphone]
    shape: box
    pos: [8.7, 4.0, 0.75]
    size_m: [0.2, 0.2, 0.05]
    color: [0.1, 0.1, 0.1]
  - name: water bottle
    descriptions: [plastic water bottle]
    shape: bottle
    pos: [8.5, 3.5, 0.75]
    size_m: [0.07, 0.07, 0.24]
    color: [0.6, 0.8, 0.95]
    accent_color: [0.1, 0.3, 0.8]
    label: AQUA
  # --- floor ---
  - name: backpack
    descriptions: [school rucksack, bag carried on the back, backpack with a front pocket]
    shape: bag
    pos: [6.1, 2.2, 0.0]
    yaw_deg: 90
    size_m: [0.2, 0.32, 0.45]
    color: [0.15, 0.3, 0.2]
    accent_color: [0.25, 0.45, 0.3]
    pattern: fabric
  - name: waste bin
    descriptions: [office waste paper bin]
    shape: cylinder
    pos: [2.2, 2.2, 0.0]
    size_m: [0.3, 0.3, 0.4]
    color: [0.3, 0.3, 0.32]
    pattern: metal
  # --- walls ---
  - name: wall clock
    descriptions: [office wall clock]
    shape: clock
    pos: [3.5, 7.975, 2.0]
    yaw_deg: -90
    size_m: [0.05, 0.32, 0.32]
    color: [0.8, 0.8, 0.82]
  - name: whiteboard
    descriptions: [meeting room whiteboard]
    shape: board
    pos: [9.975, 4.0, 0.95]
    yaw_deg: 180
    size_m: [0.05, 1.6, 1.0]
    color: [0.97, 0.97, 0.97]
    label: "Sprint 12\nmapping demo"

robot_start: {x: 1.5, y: 1.0, yaw_deg: 0}

default_traversal: default
traversals:
  default:
    description: >-
      Straight lines along the south lane and between the desk rows with the torso down, a figure-8
      around the two desk rows (with a detour to the north-east corner), then a loop around the room
      with the torso up.
    passes:
      - torso_m: 0.0
        waypoints: [[1.5, 1.0], [9.3, 1.0], [9.3, 2.5], [7.0, 2.5], [7.0, 3.95], [1.5, 3.95]]
      - torso_m: 0.0
        waypoints: [[1.5, 3.95], [7.0, 3.95], [7.0, 1.0], [1.5, 1.0], [1.5, 3.95], [7.0, 3.95], [7.0, 6.65],
                    [9.3, 6.65], [7.0, 6.65], [1.5, 6.65], [1.5, 3.95]]
      - torso_m: 0.35
        closed: true
        waypoints: [[1.5, 3.95], [1.5, 1.0], [9.3, 1.0], [9.3, 2.5], [7.0, 2.5], [7.0, 6.65], [1.5, 6.65]]
  lines:
    description: Back-and-forth lines along the south, middle and north lanes, torso down.
    passes:
      - torso_m: 0.0
        waypoints: [[1.5, 1.0], [9.3, 1.0], [9.3, 2.5], [7.0, 2.5], [7.0, 3.95], [1.5, 3.95], [1.5, 6.65],
                    [9.3, 6.65]]
  loop:
    description: One loop around the desks and the meeting corner at mid torso height.
    passes:
      - torso_m: 0.2
        closed: true
        waypoints: [[1.5, 1.0], [9.3, 1.0], [9.3, 2.5], [7.0, 2.5], [7.0, 6.65], [1.5, 6.65]]
