"""The offline pipeline: the three cores chained over a bag as the live graph runs them (``offline``)."""
