"""Names shared by every stage that talks about the finger's joints (defined once)."""

#: The three joints, proximal to distal; every per-joint array and table is in this order.
JOINTS = ("mcp", "pip", "dip")
#: The phalanx each joint drives.
PHALANGES = ("proximal", "intermediate", "distal")
#: Wires one palm module holds (docs/model.md §1.3).
MAX_WIRES_PER_MODULE = 52
