# German relative-position lexicon. RECONSTRUCTED: the AQ-GT-A paper (section 3: "all adjectives
# and adverbs relevant to position ... into 13 distinct groups") never published its word lists.
# Sources: the 13 group names (and "weg" without a class) are the position classes of the
# reference implementation's label vocabulary; the words under each group are our choice.
# Debatable choices, kept on purpose and open to correction: "dort" under `hier` (both deictic
# "there/here"), "über" under `drauf`, "gegenüber" under `davor`, "entlang" under `hin`.
# Keys are class names of the label schema's `position` vocabulary. Format and matching rules as
# in lexicon_entities_de.yaml.
# "weg" (away) is recognised but has no class (the reference maps it to 0): it is listed under
# `_none` and votes for "no label". Common prepositions (auf, in, an, vor) are left out on
# purpose: they occur in almost every sentence and would drown the real position words.
language: de
vocabulary: position
groups:
  links: [links, linke, linken, linker, linkes, linkerhand, linksseitig, linksherum]
  drauf: [drauf, darauf, obendrauf, oben, obenauf, oberhalb, darüber, drüber, über]
  rechts: [rechts, rechte, rechten, rechter, rechtes, rechterhand, rechtsseitig, rechtsherum]
  davor: [davor, vorne, vorn, vorder, vordere, vorderen, vorderseite, gegenüber]
  drinnen: [drinnen, drin, darin, innen, innerhalb, hinein, herein, rein]
  hier: [hier, dort, hierher, hierhin]
  daneben: [daneben, neben, nebeneinander, seitlich, nebendran]
  dahinter: [dahinter, hinten, dahinten, hinter, hintere, hinteren, rückseite, hinterseite]
  zusammen: [zusammen, beieinander, aneinander, gemeinsam]
  drunter: [drunter, darunter, unten, unterhalb, untendrunter, drunten]
  hin: [hin, hinauf, hinunter, hinüber, hinab, dahin, dorthin, entlang]
  drumherum: [drumherum, herum, rundherum, ringsherum, außenherum, umher, rum]
  zwischen: [zwischen, dazwischen, zwischendrin, mittendrin, mittig]
  _none: [weg]
