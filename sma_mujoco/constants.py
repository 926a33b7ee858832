"""Constants every stage shares (defined once; this module imports nothing of the project)."""

#: The wire every default design, rig and identification uses (a preset of ``wire.materials``).
DEFAULT_MATERIAL_NAME = "150um"
#: Length of one SMA bundle: the longest that fits the palm (docs/model.md §1.1).
BUNDLE_LENGTH_M = 0.066
