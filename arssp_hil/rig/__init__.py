"""Commands for bringing up a rig: `arssp-hil rig jog` (first motion and sign checks)."""
