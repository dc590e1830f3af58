# A roll of packing tape lying flat: 76 mm cardboard core, 11 cm across, 4.8 cm tall.
builder: tape_roll
mass: 150 g
params:
  outer_radius: 5.5 cm
  inner_radius: 3.8 cm        # the 76 mm core
  height: 4.8 cm
  sectors: 16                 # convex hull sectors (collision pieces)
  chords_per_sector: 2        # 32-gon outline
