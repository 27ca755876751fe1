# gesturegen label schema v1: the 17 form-and-meaning groups of AQ-GT-A.
# Per frame, a categorical group holds -1 (corpus has no annotation), 0 (annotated, nothing
# here) or a class id 1..C (position in `classes`, counting from 1). `entity_occurrence` is a
# float in [0, 1] (or -1 when unannotated), derived from entity / position labels.
# `variants` maps spellings met in SaGA ELAN files (and English glosses) to the class name;
# matching is case-insensitive after collapsing whitespace, so only real variants are listed.
version: 1
occurrence:
  rise_s: 2.0       # linear rise from 0 to 1 over the 2 s before a label
  fall_s: 2.0       # linear fall from 1 to 0 over the 2 s after it
  sources: [spoken_entity, spoken_position, gesture_position_left, gesture_position_right]
vocabularies:
  entity:
    - {name: Hufeisen, gloss: horseshoe}
    - {name: Stockwerk, gloss: floor}
    - {name: Treppe, gloss: stairs}
    - {name: Fenster, gloss: window}
    - {name: Kirche, gloss: church}
    - {name: Tür, gloss: door, variants: [Tuer, Tur]}
    - {name: Aussenobjekte, gloss: sculpture, variants: [Außenobjekte, Aussenobjekt]}
    - {name: Lampen, gloss: lamp, variants: [Lampe]}
    - {name: Turm, gloss: tower}
    - {name: Schale, gloss: bowl}
    - {name: Straße, gloss: street, variants: [Strasse]}
    - {name: Rathaus, gloss: town hall, variants: [townhall]}
    - {name: Platz, gloss: square}
    - {name: Gebäude, gloss: building, variants: [Gebaeude]}
    - {name: Kunstobjekt, gloss: artwork}
    - {name: Dach, gloss: roof}
    - {name: Brunnen, gloss: fountain}
    - {name: Hecke, gloss: hedge}
  position:
    - {name: links, gloss: left}
    - {name: drauf, gloss: on top, variants: [darauf, "on"]}
    - {name: rechts, gloss: right}
    - {name: davor, gloss: in front, variants: [front]}
    - {name: drinnen, gloss: inside, variants: [drin]}
    - {name: hier, gloss: here}
    - {name: daneben, gloss: next to, variants: [beside]}
    - {name: dahinter, gloss: behind}
    - {name: zusammen, gloss: together}
    - {name: drunter, gloss: below, variants: [darunter, under]}
    - {name: hin, gloss: towards, variants: [toward]}
    - {name: drumherum, gloss: around, variants: [herum]}
    - {name: zwischen, gloss: between}
  phase:
    - {name: prep, gloss: preparation, variants: [preparation]}
    - {name: stroke, gloss: stroke}
    - {name: retr, gloss: retraction, variants: [retraction]}
    - {name: post.hold, gloss: post-stroke hold, variants: [post-hold, posthold, post hold]}
    - {name: pre.hold, gloss: pre-stroke hold, variants: [pre-hold, prehold, pre hold]}
  phrase:
    - {name: beat, gloss: beat}
    - {name: iconic, gloss: iconic}
    - {name: deictic, gloss: deictic, variants: [deictic-beat, deictic-discourse]}
    - {name: iconic-deictic, gloss: iconic-deictic}
    - {name: discourse, gloss: discourse, variants: [discourse/beat, discourse/indexing, discourse-beat, discourse-iconic]}
    - {name: move, gloss: move}
    - {name: iconic-beat, gloss: iconic-beat}
    - {name: iconic-deictic-beat, gloss: iconic-deictic-beat}
  hand_shape:
    - {name: B_spread, gloss: "flat hand, fingers spread"}
    - {name: B_loose_spread, gloss: "loose flat hand, spread", variants: [B_spread_loose]}
    - {name: G, gloss: index finger extended}
    - {name: 5_bent, gloss: five fingers bent}
    - {name: C, gloss: C shape}
    - {name: G_loose, gloss: loose index finger}
    - {name: "5", gloss: five fingers spread}
    - {name: C_loose, gloss: loose C shape}
    - {name: G_bent, gloss: bent index finger}
    - {name: B, gloss: flat hand}
    - {name: C_large, gloss: large C shape}
    - {name: B_loose, gloss: loose flat hand}
    - {name: C_small, gloss: small C shape}
    - {name: 5_loose, gloss: loose five}
    - {name: O, gloss: O shape}
    - {name: C_large_loose, gloss: loose large C shape}
    - {name: H_loose, gloss: loose two fingers}
    - {name: D, gloss: D shape}
  wrist_distance:
    - {name: D-CE, gloss: at the body centre}
    - {name: D-EK, gloss: elbow-knee distance}
    - {name: D-KO, gloss: at the body}
    - {name: D-O, gloss: far out}
    - {name: D-C, gloss: close}
    - {name: "0", gloss: zero}
  extent:
    - {name: "0", gloss: zero}
    - {name: SMALL, gloss: small}
    - {name: MEDIUM, gloss: medium}
    - {name: LARGE, gloss: large}
  practice:
    - {name: "0", gloss: zero}
    - {name: shaping, gloss: shaping}
    - {name: indexing, gloss: indexing, variants: [pointing]}
    - {name: shaping-modelling, gloss: shaping-modelling, variants: [drawing-modelling, modelling-drawing]}
    - {name: grasping-indexing, gloss: grasping-indexing}
    - {name: drawing, gloss: drawing}
    - {name: modelling, gloss: modelling, variants: [modeling]}
    - {name: hedging, gloss: hedging}
    - {name: grasping, gloss: grasping}
    - {name: sizing, gloss: sizing}
    - {name: counting, gloss: counting}
    - {name: action, gloss: action}
    - {name: modelling-indexing, gloss: modelling-indexing}
    - {name: shaping-sizing, gloss: shaping-sizing}
# The 17 groups, in model order. `vocabulary` names one of the lists above.
groups:
  - {name: spoken_entity, kind: categorical, vocabulary: entity, title: Spoken Entity}
  - {name: entity_occurrence, kind: continuous, title: Entity Occurrence}
  - {name: phase_left, kind: categorical, vocabulary: phase, hand: left, title: Gesture Phase (left)}
  - {name: phase_right, kind: categorical, vocabulary: phase, hand: right, title: Gesture Phase (right)}
  - {name: phrase_left, kind: categorical, vocabulary: phrase, hand: left, title: Gesture Phrase (left)}
  - {name: phrase_right, kind: categorical, vocabulary: phrase, hand: right, title: Gesture Phrase (right)}
  - {name: gesture_position_left, kind: categorical, vocabulary: position, hand: left, title: Gesture Relative Position (left)}
  - {name: gesture_position_right, kind: categorical, vocabulary: position, hand: right, title: Gesture Relative Position (right)}
  - {name: spoken_position, kind: categorical, vocabulary: position, title: Spoken Relative Position}
  - {name: hand_shape_left, kind: categorical, vocabulary: hand_shape, hand: left, title: Hand Shape (left)}
  - {name: hand_shape_right, kind: categorical, vocabulary: hand_shape, hand: right, title: Hand Shape (right)}
  - {name: wrist_distance_left, kind: categorical, vocabulary: wrist_distance, hand: left, title: Wrist Position (left)}
  - {name: wrist_distance_right, kind: categorical, vocabulary: wrist_distance, hand: right, title: Wrist Position (right)}
  - {name: extent_left, kind: categorical, vocabulary: extent, hand: left, title: Movement Extent (left)}
  - {name: extent_right, kind: categorical, vocabulary: extent, hand: right, title: Movement Extent (right)}
  - {name: practice_left, kind: categorical, vocabulary: practice, hand: left, title: Gesture Practice (left)}
  - {name: practice_right, kind: categorical, vocabulary: practice, hand: right, title: Gesture Practice (right)}
