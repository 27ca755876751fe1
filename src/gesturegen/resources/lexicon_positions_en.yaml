# English relative-position lexicon (translation of lexicon_positions_de.yaml). RECONSTRUCTED,
# like the German file (the paper published no word lists): our own translation of the German
# groups. Format and matching rules as in lexicon_entities_de.yaml; "away" has no class (German
# "weg").
language: en
vocabulary: position
groups:
  links: [left, left-hand, leftwards, to the left]
  drauf: [on top, on top of, atop, above, over, upstairs]
  rechts: [right, right-hand, rightwards, to the right]
  davor: [in front, in front of, front, ahead, opposite, facing]
  drinnen: [inside, within, indoors, into, inner]
  hier: [here, there]
  daneben: [next to, beside, besides, alongside, side by side, adjacent]
  dahinter: [behind, back, rear, at the back, backside]
  zusammen: [together]
  drunter: [below, under, underneath, beneath, bottom, downstairs]
  hin: [towards, toward, along, across, up to]
  drumherum: [around, round, surrounding]
  zwischen: [between, in between, middle, among, amid]
  _none: [away]
