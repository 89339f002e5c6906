"""Populations of eyes: a scene rendered through many eyes on Dask (``cohort``) and the images
that summarise what the population sees (``summaries``)."""
