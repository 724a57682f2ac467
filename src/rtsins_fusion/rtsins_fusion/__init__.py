"""rtsins_fusion: see package.xml for what it holds."""
