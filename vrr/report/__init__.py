"""A patient's eye explained on one page: Sloan letter charts (``optotypes``), the figures and
the simulated charts (``clinic``), the self-contained HTML report with matplotlib figures
(``page``)."""
