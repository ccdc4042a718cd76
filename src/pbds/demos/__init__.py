"""Demo programs behind `pbds demo NAME` (each a function writing files into a folder)."""
