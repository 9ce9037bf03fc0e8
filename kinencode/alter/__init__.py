"""The alteration methods: the paper's online scheme, the smooth scheme, retiming, and the one Alteration record."""
