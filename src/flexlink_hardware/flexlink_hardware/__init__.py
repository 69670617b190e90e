"""Driver node for the real arm (Quanser Q8 board) with a register-level simulated board."""
