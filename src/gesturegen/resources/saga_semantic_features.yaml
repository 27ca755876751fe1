# SaGA semantic-feature values -> the lexicon that derives labels from them (review H3).
#
# The tiers R.S.Semantic Feature (speech) and R.G.<hand> Semantic (gesture) say which semantic
# feature an interval carries ("Entity", "RelPos", "Shape", "Size", ...), not a label. The
# AQ-GT-A paper (section 3) derives labels "given the presence of an entity, relative position,
# or gesture relative position label": an entity interval is looked up in the entity lexicon
# only, a relative-position interval in the position lexicon only, and any other feature gives
# neither (gesturegen.corpora.readers.lexicons.semantic_kinds, gesturegen import saga).
#
# Values are compared after casefolding, stripping accents and dropping everything but letters
# and digits ("Rel. Pos", "rel_pos" and "RELPOS" are one value). A value listing several features
# ("Shape, RelPos", "Entity/RelPos") is split at the separators below, then at spaces, and takes
# every kind it names. Keys are lexicon kinds (lexicon_<kind>_<language>.yaml).
separators: ",;/+&|"
kinds:
  entities: [Entity, Ent, Entität, Entitaet]
  positions:
    [RelPos, Rel Pos, RelPosition, RelativePos, Relative Position, Relativposition, Position]
