# Small grocery store (the LEGS paper's "grocery store" testbed), 12 x 9 m = 108 m^2.
# Map frame: x east along the 12 m side, y north along the 9 m side, z up, floor at z = 0.
# Layout: three double-sided aisle shelves (5 m long, running east-west) in the middle, two open
# dairy coolers on the north wall, a produce stand and a bread shelf on the west wall, a checkout
# counter in the east and sacks of rice and flour on the floor by the east wall.
# Furniture and objects face local +x; yaw turns that front towards the room. Products on an aisle
# shelf's north side face north (yaw 90), on its south side south (yaw -90).
# Objects stand on surfaces: pos z = a shelf board (aisle and bread shelves, 1.6 m: 0.12 / 0.49 /
# 0.86 / 1.23 / 1.60; coolers, 2.0 m: 0.20 / 0.59 / 0.98 / 1.37, see sim.assets.shelf_board_heights),
# the produce stand top (0.80), the checkout top (0.90) or the floor (0).
# Aisle shelves have four 1.25 m bays (sim.assets.aisle_bays): products sit in x 3.04-4.23, 4.27-5.48,
# 5.52-6.73 or 6.77-7.96, on a side's half of the 0.9 m depth (|y - centre| in 0.01-0.45).
# Driving lanes (>= 0.45 m from every footprint and wall): aisles y = 1.0, 3.15, 5.35, 7.55; cross
# lanes x = 2.2, 8.8, 9.6; the checkout bypass y = 1.5 (x 9.6 - 11.3).
name: grocery
description: >-
  Grocery store with three double-sided aisles (household, cans and sauces, breakfast, pasta and
  crackers, snacks, drinks), dairy coolers, a produce stand and a checkout. Distractors: corn flakes
  and chocolate cereal side by side; ketchup next to mustard; gluten-free crackers next to rice
  crackers; peanut butter between jam and honey jars; the white milk carton in a white cooler.
room:
  size_m: [12.0, 9.0]
  wall_height_m: 3.0
  floor: {texture: tiles, color: [0.85, 0.84, 0.8]}
  walls: {texture: plaster, color: [0.82, 0.88, 0.82]}
  ceiling: {texture: concrete, color: [0.75, 0.76, 0.78]}

lights:
  - {pos: [5.5, 1.0, 2.9], diffuse: [0.45, 0.47, 0.5]}                           # fluorescent, aisle 0
  - {pos: [5.5, 3.15, 2.9], diffuse: [0.5, 0.52, 0.55]}                          # fluorescent, aisle 1
  - {pos: [5.5, 5.35, 2.9], diffuse: [0.5, 0.52, 0.55]}                          # fluorescent, aisle 2
  - {pos: [5.5, 7.55, 2.9], diffuse: [0.42, 0.46, 0.55]}                         # cool light by the coolers
  - {pos: [1.2, 4.25, 2.6], dir: [-0.3, 0.0, -1.0], diffuse: [0.5, 0.42, 0.3]}   # warm spot, produce stand
  - {pos: [10.4, 3.0, 2.7], diffuse: [0.4, 0.36, 0.3]}                           # warm pendant, checkout
  - {pos: [16.0, -4.0, 6.0], directional: true, dir: [-0.6, 0.5, -0.6], diffuse: [0.18, 0.2, 0.24]}  # daylight

furniture:
  # Three double-sided aisle shelves, long side along x.
  - {name: aisle shelf 1, kind: aisle_shelf, pos: [5.5, 2.05, 0.0], size_m: [5.0, 0.9, 1.6],
     surface: {texture: metal, color: [0.86, 0.86, 0.88]}}
  - {name: aisle shelf 2, kind: aisle_shelf, pos: [5.5, 4.25, 0.0], size_m: [5.0, 0.9, 1.6],
     surface: {texture: metal, color: [0.86, 0.86, 0.88]}}
  - {name: aisle shelf 3, kind: aisle_shelf, pos: [5.5, 6.45, 0.0], size_m: [5.0, 0.9, 1.6],
     surface: {texture: metal, color: [0.86, 0.86, 0.88]}}
  # North wall: open dairy coolers, fronts facing south.
  - {name: dairy cooler 1, kind: fridge, style: cooler, pos: [4.5, 8.6, 0.0], yaw_deg: -90, size_m: [0.8, 1.5, 2.0],
     surface: {texture: plain, color: [0.95, 0.95, 0.96]}}
  - {name: dairy cooler 2, kind: fridge, style: cooler, pos: [6.1, 8.6, 0.0], yaw_deg: -90, size_m: [0.8, 1.5, 2.0],
     surface: {texture: plain, color: [0.95, 0.95, 0.96]}}
  # West wall: produce stand and bread shelf, fronts facing east.
  - {name: produce stand, kind: box, pos: [0.9, 4.25, 0.0], size_m: [1.0, 2.2, 0.8],
     surface: {texture: wood, color: [0.6, 0.42, 0.25]}}
  - {name: bread shelf, kind: shelf, pos: [0.2, 7.2, 0.0], size_m: [0.4, 1.4, 1.6],
     surface: {texture: wood, color: [0.7, 0.55, 0.38]}}
  # East: checkout counter, front facing west.
  - {name: checkout counter, kind: counter, pos: [10.6, 3.0, 0.0], yaw_deg: 180, size_m: [0.7, 2.0, 0.9],
     surface: {texture: plain, color: [0.2, 0.35, 0.3]}}

objects:
  # --- aisle shelf 1, south side (y = 1.8, household) ---
  - name: laundry detergent
    descriptions: [jug of laundry detergent, washing liquid for clothes, detergent for the washing machine]
    shape: bottle
    pos: [3.5, 1.8, 0.12]
    yaw_deg: -90
    size_m: [0.14, 0.14, 0.33]
    color: [0.95, 0.5, 0.1]
    accent_color: [0.15, 0.3, 0.75]
    label: FRESH WASH
  - name: fabric softener
    descriptions: [bottle of fabric softener]
    shape: bottle
    pos: [3.85, 1.8, 0.12]
    yaw_deg: -90
    size_m: [0.12, 0.12, 0.3]
    color: [0.45, 0.6, 0.9]
    accent_color: [0.95, 0.95, 0.95]
    label: SOFT
  - name: paper towels
    descriptions: [pack of paper towel rolls]
    shape: cylinder
    pos: [4.6, 1.8, 0.49]
    yaw_deg: -90
    size_m: [0.12, 0.12, 0.25]
    color: [0.97, 0.97, 0.97]
    accent_color: [0.3, 0.55, 0.85]
    pattern: dots
    label: TOWELS
  - name: dish soap
    descriptions: [green dish soap bottle]
    shape: bottle
    pos: [5.9, 1.8, 0.86]
    yaw_deg: -90
    size_m: [0.06, 0.08, 0.22]
    color: [0.3, 0.75, 0.25]
    accent_color: [0.95, 0.95, 0.95]
    label: SUDS
  - name: sponges
    descriptions: [pack of kitchen sponges]
    shape: box
    pos: [6.3, 1.8, 0.86]
    yaw_deg: -90
    size_m: [0.05, 0.2, 0.07]
    color: [0.95, 0.85, 0.2]
    accent_color: [0.2, 0.6, 0.3]
    pattern: stripes
  # --- aisle shelf 1, north side (y = 2.3, sauces, cans, oils) ---
  - name: ketchup bottle
    descriptions: [bottle of tomato ketchup, red squeeze bottle of ketchup, condiment]
    shape: bottle
    pos: [3.4, 2.3, 0.49]
    yaw_deg: 90
    size_m: [0.065, 0.065, 0.22]
    color: [0.8, 0.08, 0.05]
    accent_color: [0.95, 0.95, 0.95]
    label: KETCHUP
  - name: mustard bottle
    descriptions: [yellow mustard bottle]
    shape: bottle
    pos: [3.6, 2.3, 0.49]
    yaw_deg: 90
    size_m: [0.065, 0.065, 0.2]
    color: [0.95, 0.8, 0.1]
    accent_color: [0.8, 0.1, 0.05]
    label: MUSTARD
  - name: canned soup
    descriptions: [can of tomato soup, tinned soup, soup in a metal can]
    shape: can
    pos: [4.6, 2.3, 0.86]
    yaw_deg: 90
    size_m: [0.075, 0.075, 0.1]
    color: [0.85, 0.1, 0.1]
    accent_color: [0.95, 0.95, 0.95]
    label: TOMATO SOUP
  - name: canned beans
    descriptions: [can of beans]
    shape: can
    pos: [4.8, 2.3, 0.86]
    yaw_deg: 90
    size_m: [0.075, 0.075, 0.11]
    color: [0.2, 0.5, 0.2]
    accent_color: [0.95, 0.9, 0.7]
    label: BEANS
  - name: canned corn
    descriptions: [can of sweet corn]
    shape: can
    pos: [5.0, 2.3, 0.86]
    yaw_deg: 90
    size_m: [0.075, 0.075, 0.11]
    color: [0.95, 0.8, 0.2]
    accent_color: [0.15, 0.4, 0.2]
    label: CORN
  - name: olive oil bottle
    descriptions: [bottle of extra virgin olive oil, cooking oil in a glass bottle, olive oil]
    shape: bottle
    pos: [6.0, 2.3, 1.23]
    yaw_deg: 90
    size_m: [0.07, 0.07, 0.3]
    color: [0.25, 0.35, 0.1]
    accent_color: [0.85, 0.7, 0.25]
    label: OLIVE OIL
  - name: vinegar bottle
    descriptions: [bottle of vinegar]
    shape: bottle
    pos: [6.2, 2.3, 1.23]
    yaw_deg: 90
    size_m: [0.065, 0.065, 0.28]
    color: [0.85, 0.8, 0.6]
    accent_color: [0.5, 0.1, 0.1]
    label: VINEGAR
  # --- aisle shelf 2, south side (y = 4.0, breakfast) ---
  - name: corn flakes cereal
    descriptions: [box of corn flakes, breakfast cereal flakes, cereal box]
    shape: box
    pos: [4.5, 4.0, 0.86]
    yaw_deg: -90
    size_m: [0.07, 0.19, 0.28]
    color: [0.95, 0.85, 0.2]
    accent_color: [0.9, 0.15, 0.1]
    label: CORN FLAKES
  - name: chocolate cereal
    descriptions: [box of chocolate cereal, cocoa breakfast cereal, cereal box]
    shape: box
    pos: [4.75, 4.0, 0.86]
    yaw_deg: -90
    size_m: [0.07, 0.19, 0.28]
    color: [0.4, 0.22, 0.12]
    accent_color: [0.95, 0.8, 0.3]
    label: CHOCO PUFFS
  - name: muesli box
    descriptions: [box of muesli]
    shape: box
    pos: [5.8, 4.0, 0.86]
    yaw_deg: -90
    size_m: [0.07, 0.18, 0.26]
    color: [0.55, 0.75, 0.35]
    accent_color: [0.95, 0.95, 0.9]
    label: MUESLI
  - name: peanut butter jar
    descriptions: [jar of peanut butter, nut spread, peanut butter]
    shape: jar
    pos: [3.55, 4.0, 1.23]
    yaw_deg: -90
    size_m: [0.09, 0.09, 0.12]
    color: [0.75, 0.5, 0.25]
    accent_color: [0.85, 0.15, 0.1]
    label: PEANUT BUTTER
  - name: strawberry jam
    descriptions: [jar of strawberry jam]
    shape: jar
    pos: [3.35, 4.0, 1.23]
    yaw_deg: -90
    size_m: [0.08, 0.08, 0.11]
    color: [0.7, 0.1, 0.2]
    accent_color: [0.95, 0.95, 0.95]
    pattern: checker
    label: JAM
  - name: honey jar
    descriptions: [jar of honey]
    shape: jar
    pos: [3.75, 4.0, 1.23]
    yaw_deg: -90
    size_m: [0.08, 0.08, 0.11]
    color: [0.9, 0.65, 0.15]
    accent_color: [0.25, 0.2, 0.1]
    label: HONEY
  # --- aisle shelf 2, north side (y = 4.5, pasta and crackers) ---
  - name: pasta box
    descriptions: [box of dry penne pasta, uncooked pasta, noodles in a box]
    shape: box
    pos: [6.0, 4.5, 0.49]
    yaw_deg: 90
    size_m: [0.06, 0.13, 0.22]
    color: [0.15, 0.3, 0.7]
    accent_color: [0.95, 0.95, 0.95]
    label: PENNE
  - name: spaghetti
    descriptions: [long box of spaghetti]
    shape: box
    pos: [6.25, 4.5, 0.49]
    yaw_deg: 90
    size_m: [0.04, 0.08, 0.28]
    color: [0.15, 0.3, 0.7]
    accent_color: [0.95, 0.85, 0.3]
    label: SPAGHETTI
  - name: gluten-free crackers
    descriptions: [box of gluten free crackers, wheat-free snack crackers, crackers]
    shape: box
    pos: [4.6, 4.5, 0.86]
    yaw_deg: 90
    size_m: [0.06, 0.2, 0.15]
    color: [0.3, 0.6, 0.3]
    accent_color: [0.97, 0.95, 0.85]
    label: GLUTEN FREE CRACKERS
  - name: rice crackers
    descriptions: [box of rice crackers]
    shape: box
    pos: [4.9, 4.5, 0.86]
    yaw_deg: 90
    size_m: [0.06, 0.18, 0.14]
    color: [0.9, 0.5, 0.15]
    accent_color: [0.97, 0.95, 0.85]
    label: RICE CRACKERS
  # --- aisle shelf 3, south side (y = 6.2, snacks) ---
  - name: potato chips
    descriptions: [bag of potato chips]
    shape: bag
    pos: [3.6, 6.2, 0.86]
    yaw_deg: -90
    size_m: [0.1, 0.25, 0.32]
    color: [0.9, 0.15, 0.15]
    accent_color: [0.95, 0.85, 0.2]
    label: CHIPS
  - name: pretzels
    descriptions: [bag of pretzels]
    shape: bag
    pos: [4.0, 6.2, 0.86]
    yaw_deg: -90
    size_m: [0.1, 0.22, 0.3]
    color: [0.2, 0.35, 0.7]
    accent_color: [0.8, 0.6, 0.3]
    label: PRETZELS
  - name: cookies
    descriptions: [box of chocolate chip cookies]
    shape: box
    pos: [5.0, 6.2, 1.23]
    yaw_deg: -90
    size_m: [0.08, 0.22, 0.1]
    color: [0.3, 0.15, 0.45]
    accent_color: [0.9, 0.75, 0.5]
    label: COOKIES
  # --- aisle shelf 3, north side (y = 6.7, drinks) ---
  - name: bottled water
    descriptions: [bottle of spring water]
    shape: bottle
    pos: [6.0, 6.7, 0.12]
    yaw_deg: 90
    size_m: [0.07, 0.07, 0.25]
    color: [0.6, 0.8, 0.95]
    accent_color: [0.1, 0.3, 0.8]
    label: SPRING
  - name: soda cans
    descriptions: [can of cola]
    shape: can
    pos: [6.3, 6.7, 0.49]
    yaw_deg: 90
    size_m: [0.066, 0.066, 0.12]
    color: [0.75, 0.05, 0.1]
    label: COLA
  - name: coffee beans
    descriptions: [bag of coffee beans]
    shape: bag
    pos: [7.2, 6.7, 0.86]
    yaw_deg: 90
    size_m: [0.08, 0.15, 0.22]
    color: [0.15, 0.1, 0.08]
    accent_color: [0.8, 0.6, 0.3]
    label: ESPRESSO
  # --- dairy cooler 1 (boards 0.20 / 0.59 / 0.98 / 1.37) ---
  - name: milk carton
    descriptions: [carton of milk, dairy milk in a gable-top carton, milk]
    shape: carton
    pos: [4.2, 8.45, 0.98]
    yaw_deg: -90
    size_m: [0.095, 0.095, 0.25]
    color: [0.97, 0.97, 0.97]
    accent_color: [0.2, 0.4, 0.85]
    label: MILK
  - name: butter
    descriptions: [pack of butter]
    shape: box
    pos: [4.8, 8.45, 0.98]
    yaw_deg: -90
    size_m: [0.06, 0.12, 0.05]
    color: [0.98, 0.9, 0.5]
    label: BUTTER
  - name: orange juice carton
    descriptions: [carton of orange juice, fruit juice carton, orange juice]
    shape: carton
    pos: [4.4, 8.45, 0.59]
    yaw_deg: -90
    size_m: [0.09, 0.09, 0.24]
    color: [0.98, 0.6, 0.1]
    accent_color: [0.3, 0.6, 0.2]
    label: ORANGE JUICE
  - name: yogurt cups
    descriptions: [cups of yogurt]
    shape: cylinder
    pos: [4.9, 8.45, 0.59]
    yaw_deg: -90
    size_m: [0.08, 0.08, 0.09]
    color: [0.95, 0.95, 0.97]
    accent_color: [0.6, 0.3, 0.6]
    label: YOGURT
  # --- dairy cooler 2 ---
  - name: egg carton
    descriptions: [carton of a dozen eggs, box of chicken eggs, eggs]
    shape: box
    pos: [6.0, 8.45, 1.37]
    yaw_deg: -90
    size_m: [0.11, 0.3, 0.07]
    color: [0.85, 0.78, 0.62]
    accent_color: [0.7, 0.62, 0.48]
    pattern: dots
    label: 12 EGGS
  - name: cheese
    descriptions: [block of cheese]
    shape: box
    pos: [6.1, 8.45, 0.98]
    yaw_deg: -90
    size_m: [0.08, 0.15, 0.05]
    color: [0.98, 0.8, 0.2]
    label: CHEDDAR
  # --- produce stand (west wall, top z = 0.80) ---
  - name: apples
    descriptions: [pile of red apples, fresh apples, fruit]
    shape: fruit_pile
    pos: [0.9, 3.5, 0.8]
    size_m: [0.4, 0.5, 0.16]
    color: [0.8, 0.08, 0.08]
    accent_color: [0.55, 0.75, 0.2]
  - name: oranges
    descriptions: [pile of oranges]
    shape: fruit_pile
    pos: [0.9, 4.1, 0.8]
    size_m: [0.4, 0.5, 0.16]
    color: [0.98, 0.55, 0.05]
  - name: bananas
    descriptions: [bunch of bananas]
    shape: bananas
    pos: [0.9, 4.65, 0.8]
    yaw_deg: 90
    size_m: [0.25, 0.18, 0.07]
    color: [0.98, 0.85, 0.2]
  - name: lemons
    descriptions: [pile of lemons]
    shape: fruit_pile
    pos: [0.9, 5.1, 0.8]
    size_m: [0.3, 0.3, 0.1]
    color: [0.98, 0.92, 0.2]
  # --- bread shelf (west wall, boards 0.12 / 0.49 / 0.86 / 1.23 / 1.60) ---
  - name: bread loaf
    descriptions: [loaf of bread in a bag]
    shape: bag
    pos: [0.2, 7.0, 0.86]
    size_m: [0.12, 0.28, 0.13]
    color: [0.85, 0.65, 0.4]
    accent_color: [0.95, 0.95, 0.9]
    label: BREAD
  - name: bagels
    descriptions: [bag of bagels]
    shape: bag
    pos: [0.2, 7.45, 0.49]
    size_m: [0.12, 0.25, 0.15]
    color: [0.8, 0.6, 0.35]
    accent_color: [0.2, 0.35, 0.6]
    label: BAGELS
  # --- checkout counter (east, top z = 0.90) ---
  - name: chocolate bar
    descriptions: [bar of milk chocolate, chocolate candy bar, sweet snack]
    shape: box
    pos: [10.45, 2.4, 0.9]
    size_m: [0.08, 0.16, 0.015]
    color: [0.35, 0.18, 0.1]
    accent_color: [0.85, 0.7, 0.3]
    label: CHOCOLATE
  - name: candy jar
    descriptions: [jar of candy]
    shape: jar
    pos: [10.45, 2.8, 0.9]
    size_m: [0.12, 0.12, 0.18]
    color: [0.9, 0.4, 0.6]
    accent_color: [0.95, 0.95, 0.95]
    pattern: dots
  - name: cash register
    descriptions: [checkout till]
    shape: box
    pos: [10.65, 3.6, 0.9]
    yaw_deg: 180
    size_m: [0.35, 0.35, 0.2]
    color: [0.25, 0.25, 0.27]
    accent_color: [0.1, 0.5, 0.3]
    label: CHECKOUT
  # --- floor (east wall) ---
  - name: bag of rice
    descriptions: [sack of basmati rice, large bag of rice, grain]
    shape: bag
    pos: [11.65, 6.3, 0.0]
    yaw_deg: 180
    size_m: [0.12, 0.3, 0.45]
    color: [0.95, 0.94, 0.9]
    accent_color: [0.2, 0.55, 0.3]
    label: BASMATI RICE
  - name: bag of flour
    descriptions: [sack of flour]
    shape: bag
    pos: [11.65, 6.8, 0.0]
    yaw_deg: 180
    size_m: [0.12, 0.28, 0.4]
    color: [0.92, 0.9, 0.85]
    accent_color: [0.7, 0.2, 0.15]
    label: FLOUR
  # --- shelf stock: rows of everyday products (non-query fillers) at the front edge of the aisle
  # and cooler boards, so the shelves look stocked like a real store ---
  - {name: paper napkins 1, shape: box, pos: [4.090, 1.690, 0.12], yaw_deg: -90, size_m: [0.12, 0.22, 0.1], color: [0.96, 0.96, 0.96], accent_color: [0.4, 0.6, 0.85], label: NAPKINS}
  - {name: toilet paper 1, shape: box, pos: [3.320, 1.730, 0.49], yaw_deg: -90, size_m: [0.2, 0.3, 0.25], color: [0.95, 0.95, 0.97], accent_color: [0.55, 0.75, 0.95], label: SOFT ROLLS, pattern: dots}
  - {name: toilet paper 2, shape: box, pos: [3.950, 1.730, 0.49], yaw_deg: -90, size_m: [0.2, 0.3, 0.25], color: [0.95, 0.95, 0.97], accent_color: [0.55, 0.75, 0.95], label: SOFT ROLLS, pattern: dots}
  - {name: paper napkins 2, shape: box, pos: [3.170, 1.690, 1.23], yaw_deg: -90, size_m: [0.12, 0.22, 0.1], color: [0.96, 0.96, 0.96], accent_color: [0.4, 0.6, 0.85], label: NAPKINS}
  - {name: paper napkins 3, shape: box, pos: [3.640, 1.690, 1.23], yaw_deg: -90, size_m: [0.12, 0.22, 0.1], color: [0.96, 0.96, 0.96], accent_color: [0.4, 0.6, 0.85], label: NAPKINS}
  - {name: toilet paper 3, shape: box, pos: [3.610, 1.730, 1.60], yaw_deg: -90, size_m: [0.2, 0.3, 0.25], color: [0.95, 0.95, 0.97], accent_color: [0.55, 0.75, 0.95], label: SOFT ROLLS, pattern: dots}
  - {name: paper napkins 4, shape: box, pos: [6.150, 1.690, 0.49], yaw_deg: -90, size_m: [0.12, 0.22, 0.1], color: [0.96, 0.96, 0.96], accent_color: [0.4, 0.6, 0.85], label: NAPKINS}
  - {name: soap bars 1, shape: box, pos: [5.700, 1.655, 1.23], yaw_deg: -90, size_m: [0.05, 0.1, 0.06], color: [0.6, 0.35, 0.7], accent_color: [0.95, 0.95, 0.95], label: SOAP}
  - {name: soap bars 2, shape: box, pos: [5.930, 1.655, 1.23], yaw_deg: -90, size_m: [0.05, 0.1, 0.06], color: [0.6, 0.35, 0.7], accent_color: [0.95, 0.95, 0.95], label: SOAP}
  - {name: soap bars 3, shape: box, pos: [6.160, 1.655, 1.23], yaw_deg: -90, size_m: [0.05, 0.1, 0.06], color: [0.6, 0.35, 0.7], accent_color: [0.95, 0.95, 0.95], label: SOAP}
  - {name: paper napkins 5, shape: box, pos: [6.920, 1.690, 0.12], yaw_deg: -90, size_m: [0.12, 0.22, 0.1], color: [0.96, 0.96, 0.96], accent_color: [0.4, 0.6, 0.85], label: NAPKINS}
  - {name: paper napkins 6, shape: box, pos: [7.390, 1.690, 0.12], yaw_deg: -90, size_m: [0.12, 0.22, 0.1], color: [0.96, 0.96, 0.96], accent_color: [0.4, 0.6, 0.85], label: NAPKINS}
  - {name: toilet paper 4, shape: box, pos: [7.250, 1.730, 1.60], yaw_deg: -90, size_m: [0.2, 0.3, 0.25], color: [0.95, 0.95, 0.97], accent_color: [0.55, 0.75, 0.95], label: SOFT ROLLS, pattern: dots}
  - {name: tuna cans 1, shape: cylinder, pos: [4.432, 2.427, 0.12], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 2, shape: cylinder, pos: [4.632, 2.427, 0.12], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 3, shape: cylinder, pos: [4.832, 2.427, 0.12], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 4, shape: cylinder, pos: [4.412, 2.427, 1.23], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 5, shape: cylinder, pos: [4.612, 2.427, 1.23], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 6, shape: cylinder, pos: [4.812, 2.427, 1.23], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: salsa jar 1, shape: jar, pos: [5.830, 2.430, 0.12], yaw_deg: 90, size_m: [0.08, 0.08, 0.12], color: [0.75, 0.2, 0.1], accent_color: [0.1, 0.1, 0.1], label: SALSA}
  - {name: salsa jar 2, shape: jar, pos: [6.020, 2.430, 0.12], yaw_deg: 90, size_m: [0.08, 0.08, 0.12], color: [0.75, 0.2, 0.1], accent_color: [0.1, 0.1, 0.1], label: SALSA}
  - {name: salsa jar 3, shape: jar, pos: [6.210, 2.430, 0.12], yaw_deg: 90, size_m: [0.08, 0.08, 0.12], color: [0.75, 0.2, 0.1], accent_color: [0.1, 0.1, 0.1], label: SALSA}
  - {name: canned tomatoes 1, shape: cylinder, pos: [5.897, 2.433, 0.49], yaw_deg: 90, size_m: [0.075, 0.075, 0.11], color: [0.8, 0.15, 0.1], label: TOMATOES}
  - {name: canned tomatoes 2, shape: cylinder, pos: [6.077, 2.433, 0.49], yaw_deg: 90, size_m: [0.075, 0.075, 0.11], color: [0.8, 0.15, 0.1], label: TOMATOES}
  - {name: canned tomatoes 3, shape: cylinder, pos: [6.257, 2.433, 0.49], yaw_deg: 90, size_m: [0.075, 0.075, 0.11], color: [0.8, 0.15, 0.1], label: TOMATOES}
  - {name: tuna cans 7, shape: cylinder, pos: [5.632, 2.427, 0.86], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 8, shape: cylinder, pos: [5.832, 2.427, 0.86], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 9, shape: cylinder, pos: [6.032, 2.427, 0.86], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: canned tomatoes 4, shape: cylinder, pos: [7.007, 2.433, 0.12], yaw_deg: 90, size_m: [0.075, 0.075, 0.11], color: [0.8, 0.15, 0.1], label: TOMATOES}
  - {name: canned tomatoes 5, shape: cylinder, pos: [7.187, 2.433, 0.12], yaw_deg: 90, size_m: [0.075, 0.075, 0.11], color: [0.8, 0.15, 0.1], label: TOMATOES}
  - {name: canned tomatoes 6, shape: cylinder, pos: [7.367, 2.433, 0.12], yaw_deg: 90, size_m: [0.075, 0.075, 0.11], color: [0.8, 0.15, 0.1], label: TOMATOES}
  - {name: tuna cans 10, shape: cylinder, pos: [6.862, 2.427, 0.49], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 11, shape: cylinder, pos: [7.062, 2.427, 0.49], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: tuna cans 12, shape: cylinder, pos: [7.262, 2.427, 0.49], yaw_deg: 90, size_m: [0.085, 0.085, 0.045], color: [0.15, 0.35, 0.7], label: TUNA}
  - {name: green tea 1, shape: box, pos: [3.320, 3.865, 0.12], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: green tea 2, shape: box, pos: [3.630, 3.865, 0.12], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: green tea 3, shape: box, pos: [3.940, 3.865, 0.12], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: coffee can 1, shape: cylinder, pos: [3.400, 3.880, 0.49], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 2, shape: cylinder, pos: [3.630, 3.880, 0.49], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 3, shape: cylinder, pos: [3.860, 3.880, 0.49], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: sugar box 1, shape: box, pos: [3.450, 3.870, 0.86], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 2, shape: box, pos: [3.760, 3.870, 0.86], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 3, shape: box, pos: [4.070, 3.870, 0.86], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: green tea 4, shape: box, pos: [3.210, 3.865, 1.23], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: green tea 5, shape: box, pos: [3.520, 3.865, 1.23], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: green tea 6, shape: box, pos: [3.830, 3.865, 1.23], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: coffee can 4, shape: cylinder, pos: [4.450, 3.880, 1.23], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 5, shape: cylinder, pos: [4.680, 3.880, 1.23], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 6, shape: cylinder, pos: [4.910, 3.880, 1.23], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: sugar box 4, shape: box, pos: [4.510, 3.870, 1.60], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 5, shape: box, pos: [4.820, 3.870, 1.60], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 6, shape: box, pos: [5.130, 3.870, 1.60], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 7, shape: box, pos: [5.940, 3.870, 0.12], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 8, shape: box, pos: [6.250, 3.870, 0.12], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 9, shape: box, pos: [6.560, 3.870, 0.12], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: coffee can 7, shape: cylinder, pos: [6.060, 3.880, 0.86], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 8, shape: cylinder, pos: [6.290, 3.880, 0.86], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 9, shape: cylinder, pos: [6.520, 3.880, 0.86], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: sugar box 10, shape: box, pos: [5.890, 3.870, 1.23], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 11, shape: box, pos: [6.200, 3.870, 1.23], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: sugar box 12, shape: box, pos: [6.510, 3.870, 1.23], yaw_deg: -90, size_m: [0.08, 0.14, 0.18], color: [0.95, 0.95, 0.97], accent_color: [0.2, 0.35, 0.75], label: SUGAR}
  - {name: coffee can 10, shape: cylinder, pos: [7.120, 3.880, 0.49], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 11, shape: cylinder, pos: [7.350, 3.880, 0.49], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 12, shape: cylinder, pos: [7.580, 3.880, 0.49], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: green tea 7, shape: box, pos: [7.180, 3.865, 1.23], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: green tea 8, shape: box, pos: [7.490, 3.865, 1.23], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: green tea 9, shape: box, pos: [7.800, 3.865, 1.23], yaw_deg: -90, size_m: [0.07, 0.14, 0.08], color: [0.35, 0.6, 0.3], accent_color: [0.95, 0.95, 0.85], label: GREEN TEA}
  - {name: coffee can 13, shape: cylinder, pos: [7.030, 3.880, 1.60], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 14, shape: cylinder, pos: [7.260, 3.880, 1.60], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: coffee can 15, shape: cylinder, pos: [7.490, 3.880, 1.60], yaw_deg: -90, size_m: [0.1, 0.1, 0.15], color: [0.35, 0.2, 0.12], label: COFFEE}
  - {name: lentils 1, shape: box, pos: [3.365, 4.630, 1.23], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 2, shape: box, pos: [3.695, 4.630, 1.23], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 3, shape: box, pos: [4.025, 4.630, 1.23], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: couscous box 1, shape: box, pos: [4.370, 4.640, 0.49], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 2, shape: box, pos: [4.680, 4.640, 0.49], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 3, shape: box, pos: [4.990, 4.640, 0.49], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 4, shape: box, pos: [5.940, 4.640, 0.12], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 5, shape: box, pos: [6.250, 4.640, 0.12], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 6, shape: box, pos: [6.560, 4.640, 0.12], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: lentils 4, shape: box, pos: [5.785, 4.630, 1.23], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 5, shape: box, pos: [6.115, 4.630, 1.23], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 6, shape: box, pos: [6.445, 4.630, 1.23], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: couscous box 7, shape: box, pos: [5.950, 4.640, 1.60], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 8, shape: box, pos: [6.260, 4.640, 1.60], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: couscous box 9, shape: box, pos: [6.570, 4.640, 1.60], yaw_deg: 90, size_m: [0.06, 0.14, 0.2], color: [0.95, 0.8, 0.3], accent_color: [0.6, 0.3, 0.1], label: COUSCOUS}
  - {name: lentils 7, shape: box, pos: [7.315, 4.630, 0.86], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 8, shape: box, pos: [7.645, 4.630, 0.86], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 9, shape: box, pos: [6.865, 4.630, 1.60], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 10, shape: box, pos: [7.195, 4.630, 1.60], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: lentils 11, shape: box, pos: [7.525, 4.630, 1.60], yaw_deg: 90, size_m: [0.08, 0.15, 0.2], color: [0.9, 0.5, 0.2], accent_color: [0.3, 0.5, 0.2], label: LENTILS}
  - {name: popcorn 1, shape: box, pos: [3.545, 6.060, 0.12], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 2, shape: box, pos: [3.875, 6.060, 0.12], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: mixed nuts 1, shape: cylinder, pos: [3.115, 6.075, 1.23], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 2, shape: cylinder, pos: [3.325, 6.075, 1.23], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 3, shape: cylinder, pos: [3.535, 6.075, 1.23], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: popcorn 3, shape: box, pos: [3.535, 6.060, 1.60], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 4, shape: box, pos: [3.865, 6.060, 1.60], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 5, shape: box, pos: [4.475, 6.060, 0.49], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 6, shape: box, pos: [4.805, 6.060, 0.49], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 7, shape: box, pos: [5.135, 6.060, 0.49], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: mixed nuts 4, shape: cylinder, pos: [5.875, 6.075, 0.49], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 5, shape: cylinder, pos: [6.085, 6.075, 0.49], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 6, shape: cylinder, pos: [6.295, 6.075, 0.49], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: popcorn 8, shape: box, pos: [5.835, 6.060, 1.60], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 9, shape: box, pos: [6.165, 6.060, 1.60], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 10, shape: box, pos: [6.495, 6.060, 1.60], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: mixed nuts 7, shape: cylinder, pos: [7.095, 6.075, 0.12], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 8, shape: cylinder, pos: [7.305, 6.075, 0.12], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 9, shape: cylinder, pos: [7.515, 6.075, 0.12], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 10, shape: cylinder, pos: [7.205, 6.075, 0.86], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 11, shape: cylinder, pos: [7.415, 6.075, 0.86], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 12, shape: cylinder, pos: [7.625, 6.075, 0.86], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: popcorn 11, shape: box, pos: [7.075, 6.060, 1.23], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 12, shape: box, pos: [7.405, 6.060, 1.23], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: popcorn 13, shape: box, pos: [7.735, 6.060, 1.23], yaw_deg: -90, size_m: [0.06, 0.15, 0.2], color: [0.85, 0.1, 0.1], accent_color: [0.98, 0.95, 0.8], label: POPCORN, pattern: stripes}
  - {name: mixed nuts 13, shape: cylinder, pos: [7.045, 6.075, 1.60], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 14, shape: cylinder, pos: [7.255, 6.075, 1.60], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: mixed nuts 15, shape: cylinder, pos: [7.465, 6.075, 1.60], yaw_deg: -90, size_m: [0.09, 0.09, 0.12], color: [0.55, 0.35, 0.2], label: NUTS}
  - {name: sparkling water 1, shape: bottle, pos: [3.125, 6.835, 0.12], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 2, shape: bottle, pos: [3.295, 6.835, 0.12], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 3, shape: bottle, pos: [3.465, 6.835, 0.12], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 4, shape: bottle, pos: [3.225, 6.835, 1.23], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 5, shape: bottle, pos: [3.395, 6.835, 1.23], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 6, shape: bottle, pos: [3.565, 6.835, 1.23], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: iced tea 1, shape: bottle, pos: [3.435, 6.835, 1.60], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 2, shape: bottle, pos: [3.605, 6.835, 1.60], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 3, shape: bottle, pos: [3.775, 6.835, 1.60], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 4, shape: bottle, pos: [4.635, 6.835, 0.12], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 5, shape: bottle, pos: [4.805, 6.835, 0.12], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 6, shape: bottle, pos: [4.975, 6.835, 0.12], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: dog food 1, shape: box, pos: [4.585, 6.820, 0.49], yaw_deg: 90, size_m: [0.1, 0.25, 0.3], color: [0.55, 0.35, 0.15], accent_color: [0.9, 0.75, 0.2], label: DOG FOOD}
  - {name: dog food 2, shape: box, pos: [5.115, 6.820, 0.49], yaw_deg: 90, size_m: [0.1, 0.25, 0.3], color: [0.55, 0.35, 0.15], accent_color: [0.9, 0.75, 0.2], label: DOG FOOD}
  - {name: sparkling water 7, shape: bottle, pos: [5.995, 6.835, 0.49], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 8, shape: bottle, pos: [6.165, 6.835, 0.49], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 9, shape: bottle, pos: [6.335, 6.835, 0.49], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: dog food 3, shape: box, pos: [5.905, 6.820, 1.23], yaw_deg: 90, size_m: [0.1, 0.25, 0.3], color: [0.55, 0.35, 0.15], accent_color: [0.9, 0.75, 0.2], label: DOG FOOD}
  - {name: dog food 4, shape: box, pos: [6.435, 6.820, 1.23], yaw_deg: 90, size_m: [0.1, 0.25, 0.3], color: [0.55, 0.35, 0.15], accent_color: [0.9, 0.75, 0.2], label: DOG FOOD}
  - {name: sparkling water 10, shape: bottle, pos: [5.905, 6.835, 1.60], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 11, shape: bottle, pos: [6.075, 6.835, 1.60], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: sparkling water 12, shape: bottle, pos: [6.245, 6.835, 1.60], yaw_deg: 90, size_m: [0.07, 0.07, 0.28], color: [0.7, 0.9, 0.75], accent_color: [0.2, 0.5, 0.3], label: SPARKLING}
  - {name: iced tea 7, shape: bottle, pos: [7.055, 6.835, 0.49], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 8, shape: bottle, pos: [7.225, 6.835, 0.49], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: iced tea 9, shape: bottle, pos: [7.395, 6.835, 0.49], yaw_deg: 90, size_m: [0.07, 0.07, 0.25], color: [0.75, 0.45, 0.1], accent_color: [0.95, 0.95, 0.95], label: ICED TEA}
  - {name: dog food 5, shape: box, pos: [7.235, 6.820, 0.86], yaw_deg: 90, size_m: [0.1, 0.25, 0.3], color: [0.55, 0.35, 0.15], accent_color: [0.9, 0.75, 0.2], label: DOG FOOD}
  - {name: dog food 6, shape: box, pos: [7.765, 6.820, 0.86], yaw_deg: 90, size_m: [0.1, 0.25, 0.3], color: [0.55, 0.35, 0.15], accent_color: [0.9, 0.75, 0.2], label: DOG FOOD}
  - {name: yogurt 1, shape: cylinder, pos: [3.860, 8.270, 0.20], yaw_deg: -90, size_m: [0.08, 0.08, 0.09], color: [0.95, 0.95, 0.97], label: YOGURT}
  - {name: yogurt 2, shape: cylinder, pos: [4.060, 8.270, 0.20], yaw_deg: -90, size_m: [0.08, 0.08, 0.09], color: [0.95, 0.95, 0.97], label: YOGURT}
  - {name: yogurt 3, shape: cylinder, pos: [4.160, 8.270, 0.20], yaw_deg: -90, size_m: [0.08, 0.08, 0.09], color: [0.95, 0.95, 0.97], label: YOGURT}
  - {name: cream cheese 1, shape: box, pos: [4.585, 8.260, 0.20], yaw_deg: -90, size_m: [0.06, 0.11, 0.05], color: [0.85, 0.9, 0.98], accent_color: [0.2, 0.35, 0.7], label: CREAM CHEESE}
  - {name: cream cheese 2, shape: box, pos: [4.715, 8.260, 0.20], yaw_deg: -90, size_m: [0.06, 0.11, 0.05], color: [0.85, 0.9, 0.98], accent_color: [0.2, 0.35, 0.7], label: CREAM CHEESE}
  - {name: cream cheese 3, shape: box, pos: [4.845, 8.260, 0.20], yaw_deg: -90, size_m: [0.06, 0.11, 0.05], color: [0.85, 0.9, 0.98], accent_color: [0.2, 0.35, 0.7], label: CREAM CHEESE}
  - {name: cream cheese 4, shape: box, pos: [3.875, 8.260, 0.59], yaw_deg: -90, size_m: [0.06, 0.11, 0.05], color: [0.85, 0.9, 0.98], accent_color: [0.2, 0.35, 0.7], label: CREAM CHEESE}
  - {name: cream cheese 5, shape: box, pos: [4.135, 8.260, 0.59], yaw_deg: -90, size_m: [0.06, 0.11, 0.05], color: [0.85, 0.9, 0.98], accent_color: [0.2, 0.35, 0.7], label: CREAM CHEESE}
  - {name: cream cheese 6, shape: box, pos: [4.265, 8.260, 0.59], yaw_deg: -90, size_m: [0.06, 0.11, 0.05], color: [0.85, 0.9, 0.98], accent_color: [0.2, 0.35, 0.7], label: CREAM CHEESE}
  - {name: cheese slices 1, shape: box, pos: [4.590, 8.280, 0.59], yaw_deg: -90, size_m: [0.1, 0.12, 0.03], color: [0.98, 0.75, 0.2], accent_color: [0.8, 0.15, 0.1], label: SLICES}
  - {name: cheese slices 2, shape: box, pos: [4.730, 8.280, 0.59], yaw_deg: -90, size_m: [0.1, 0.12, 0.03], color: [0.98, 0.75, 0.2], accent_color: [0.8, 0.15, 0.1], label: SLICES}
  - {name: cheese slices 3, shape: box, pos: [4.870, 8.280, 0.59], yaw_deg: -90, size_m: [0.1, 0.12, 0.03], color: [0.98, 0.75, 0.2], accent_color: [0.8, 0.15, 0.1], label: SLICES}
  - {name: sour cream 1, shape: cylinder, pos: [4.580, 8.280, 0.98], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 2, shape: cylinder, pos: [4.700, 8.280, 0.98], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 3, shape: cylinder, pos: [4.820, 8.280, 0.98], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 4, shape: cylinder, pos: [3.870, 8.280, 1.37], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 5, shape: cylinder, pos: [3.990, 8.280, 1.37], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 6, shape: cylinder, pos: [4.110, 8.280, 1.37], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: yogurt 4, shape: cylinder, pos: [4.570, 8.270, 1.37], yaw_deg: -90, size_m: [0.08, 0.08, 0.09], color: [0.95, 0.95, 0.97], label: YOGURT}
  - {name: yogurt 5, shape: cylinder, pos: [4.670, 8.270, 1.37], yaw_deg: -90, size_m: [0.08, 0.08, 0.09], color: [0.95, 0.95, 0.97], label: YOGURT}
  - {name: yogurt 6, shape: cylinder, pos: [4.770, 8.270, 1.37], yaw_deg: -90, size_m: [0.08, 0.08, 0.09], color: [0.95, 0.95, 0.97], label: YOGURT}
  - {name: cheese slices 4, shape: box, pos: [5.480, 8.280, 0.20], yaw_deg: -90, size_m: [0.1, 0.12, 0.03], color: [0.98, 0.75, 0.2], accent_color: [0.8, 0.15, 0.1], label: SLICES}
  - {name: cheese slices 5, shape: box, pos: [5.620, 8.280, 0.20], yaw_deg: -90, size_m: [0.1, 0.12, 0.03], color: [0.98, 0.75, 0.2], accent_color: [0.8, 0.15, 0.1], label: SLICES}
  - {name: cheese slices 6, shape: box, pos: [5.760, 8.280, 0.20], yaw_deg: -90, size_m: [0.1, 0.12, 0.03], color: [0.98, 0.75, 0.2], accent_color: [0.8, 0.15, 0.1], label: SLICES}
  - {name: sour cream 7, shape: cylinder, pos: [6.180, 8.280, 0.20], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 8, shape: cylinder, pos: [6.300, 8.280, 0.20], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}
  - {name: sour cream 9, shape: cylinder, pos: [6.420, 8.280, 0.20], yaw_deg: -90, size_m: [0.1, 0.1, 0.08], color: [0.95, 0.95, 0.9], label: SOUR CREAM}

robot_start: {x: 2.2, y: 1.0, yaw_deg: 0}

default_traversal: default
traversals:
  default:
    description: >-
      Straight lines snaking through the four aisles with the torso down, a figure-8 around the two
      northern aisle shelves (with a detour to the rice by the east wall), then a loop around the
      store past the checkout with the torso up.
    passes:
      - torso_m: 0.0
        waypoints: [[2.2, 1.0], [9.6, 1.0], [9.6, 3.15], [2.2, 3.15], [2.2, 5.35], [8.8, 5.35], [8.8, 7.55],
                    [2.2, 7.55]]
      - torso_m: 0.0
        waypoints: [[2.2, 7.55], [8.8, 7.55], [11.3, 7.55], [8.8, 7.55], [8.8, 5.35], [2.2, 5.35], [2.2, 3.15],
                    [8.8, 3.15], [8.8, 5.35], [2.2, 5.35], [2.2, 7.55]]
      - torso_m: 0.35
        closed: true
        waypoints: [[2.2, 7.55], [2.2, 1.0], [11.3, 1.0], [11.3, 1.5], [9.6, 1.5], [9.6, 7.55]]
  lines:
    description: Straight lines through every aisle and past the checkout, torso down.
    passes:
      - torso_m: 0.0
        waypoints: [[2.2, 1.0], [11.3, 1.0], [11.3, 1.5], [9.6, 1.5], [9.6, 3.15], [2.2, 3.15], [2.2, 5.35],
                    [9.6, 5.35], [9.6, 7.55], [2.2, 7.55]]
  loop:
    description: One loop around the aisle shelves at mid torso height.
    passes:
      - torso_m: 0.2
        closed: true
        waypoints: [[2.2, 1.0], [9.6, 1.0], [9.6, 7.55], [2.2, 7.55]]
