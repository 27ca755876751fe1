# German entity lexicon for SaGA-style route descriptions. RECONSTRUCTED: the AQ-GT-A paper
# (section 3: "we first manually classified all nouns relevant to entities ... into 18 distinct
# groups") never published its word lists. Sources of this reconstruction: the 18 group names
# and their order are the entity classes of the reference implementation's label vocabulary
# (docs/decisions.md, "Lexicons"); the few example words it shows (Kirche: kirche, kapelle,
# moschee; Treppe: treppe, wendeltreppe, leiter) all match here; every other word was chosen by us
# from the SaGA route domain (a town tour: buildings, streets, fountain, sculptures) and common
# German inflections and compounds. Treat the word lists as a best effort, not the paper's.
# Keys are class names of the label schema's `entity` vocabulary (gesturegen labels); values are
# words. Entries are compared after gesturegen.data.features.text.normalize_word (lowercase, accents
# stripped: "Tür" and "tur" are the same entry). A leading "*" matches word endings (German
# compounds: "*kirche" matches "Dorfkirche"); several words in one entry match consecutive
# words ("town hall"). The key `_none` lists words that are recognised but give no class:
# they vote for "no label".
language: de
vocabulary: entity
groups:
  Hufeisen: [hufeisen, hufeisens, hufeisenform, hufeisenförmig, hufeisenförmige, hufeisenförmigen, u-form, u-förmig, u-förmige, u-förmigen]
  Stockwerk: [stockwerk, stockwerke, stockwerken, stock, stöcke, etage, etagen, geschoss, geschosse, "*geschoss", ebene, ebenen]
  Treppe: [treppe, treppen, "*treppe", "*treppen", leiter, leitern, stufe, stufen, treppenhaus, aufgang, aufgänge]
  Fenster: [fenster, "*fenster", fensterchen, fensterscheibe, scheibe, scheiben, fensterreihe, fensterreihen]
  Kirche: [kirche, kirchen, "*kirche", kapelle, kapellen, moschee, moscheen, dom, kathedrale, münster, basilika, gotteshaus]
  Tür: [tür, türen, haustür, eingangstür, tor, tore, eingang, eingänge, haupteingang, pforte, portal]
  Aussenobjekte: [skulptur, skulpturen, statue, statuen, figur, figuren, denkmal, denkmäler, säule, säulen, bank, bänke, baum, bäume, mast, masten]
  Lampen: [lampe, lampen, "*lampe", "*lampen", laterne, laternen, "*laterne", "*laternen", leuchte, leuchten, straßenbeleuchtung]
  Turm: [turm, türme, "*turm", "*türme", türmchen, kirchturm, kirchtürme, glockenturm, zwiebelturm, kirchturmspitze, turmspitze]
  Schale: [schale, schalen, "*schale", schüssel, schüsseln, becken, wasserbecken, "*becken"]
  Straße: [straße, straßen, "*straße", strasse, strassen, "*strasse", gasse, gassen, allee, kreuzung, kreuzungen, abzweigung, kurve, fahrbahn, bürgersteig, gehweg, fußweg]
  Rathaus: [rathaus, rathauses, rathäuser, stadthalle, verwaltungsgebäude]
  Platz: [platz, plätze, "*platz", innenhof, hof, kreisverkehr, kreisel]
  Gebäude: [gebäude, "*gebäude", haus, häuser, bau, bauwerk, bauwerke, hochhaus, hochhäuser, villa, gebäudeteil, flügel, seitenflügel]
  Kunstobjekt: [kunstobjekt, kunstobjekte, kunstwerk, kunstwerke, kunst, objekt, objekte, plastik, plastiken, installation]
  Dach: [dach, dächer, "*dach", kuppel, kuppeln, giebel, dachspitze]
  Brunnen: [brunnen, "*brunnen", springbrunnen, fontäne, fontänen, wasserspiel]
  Hecke: [hecke, hecken, "*hecke", "*hecken", busch, büsche, gebüsch, strauch, sträucher]
