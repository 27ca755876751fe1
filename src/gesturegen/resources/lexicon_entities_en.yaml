# English entity lexicon (translation of lexicon_entities_de.yaml) for translated SaGA-style
# transcripts. RECONSTRUCTED, like the German file (the paper published no word lists): our own
# translation of the German groups. Format and matching rules as in the German file.
language: en
vocabulary: entity
groups:
  Hufeisen: [horseshoe, horseshoes, horseshoe-shaped, u-shape, u-shaped]
  Stockwerk: [floor, floors, storey, storeys, story, stories, level, levels, ground floor, upper floor]
  Treppe: [stairs, stair, staircase, staircases, stairway, spiral staircase, ladder, ladders, steps, step]
  Fenster: [window, windows, windowpane, pane, panes]
  Kirche: [church, churches, chapel, chapels, mosque, mosques, cathedral, cathedrals, minster, basilica]
  Tür: [door, doors, doorway, gate, gates, entrance, entrances, portal, front door]
  Aussenobjekte: [sculpture, sculptures, statue, statues, figure, figures, monument, monuments, column, columns, pillar, pillars, bench, benches, tree, trees]
  Lampen: [lamp, lamps, street lamp, street lamps, lantern, lanterns, streetlight, streetlights, light, lights]
  Turm: [tower, towers, steeple, steeples, spire, spires, bell tower, turret, turrets]
  Schale: [bowl, bowls, basin, basins, dish, dishes]
  Straße: [street, streets, road, roads, lane, lanes, alley, avenue, crossing, crossroads, intersection, junction, curve, bend, sidewalk, pavement, footpath]
  Rathaus: [town hall, city hall, townhall, cityhall]
  Platz: [square, squares, plaza, courtyard, yard, roundabout]
  Gebäude: [building, buildings, house, houses, edifice, wing, skyscraper, villa]
  Kunstobjekt: [artwork, artworks, work of art, art, art object, object, objects, installation]
  Dach: [roof, roofs, rooftop, dome, domes, gable, gables, cupola]
  Brunnen: [fountain, fountains, well, water feature]
  Hecke: [hedge, hedges, bush, bushes, shrub, shrubs, hedgerow]
