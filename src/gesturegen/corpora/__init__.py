"""Raw sources -> corpus folders: readers of real corpora, synthetic corpora, video tracking.

Nothing in the library below this package imports it (see docs/architecture.md).
"""
