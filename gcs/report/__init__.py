"""Writing run outputs: the columnar log, summary.json and figures."""
