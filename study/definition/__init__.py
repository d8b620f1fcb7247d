"""The study's definition, on the ground floor: protocol, instrument and their schema.

YAML to validated, frozen objects. Every other room (session, store, analysis, CLI) reads
the study's conditions, items, sections, scales, labels and reverse scoring from here, or
from the protocol stored with each session; this package imports nothing else of the project.
"""
