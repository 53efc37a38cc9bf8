"""Measures of a result, read off the output as written: :mod:`.metrics` (per-frame errors and
motion quality), :mod:`.report` (the JSON report) and :mod:`.plot` (its curves)."""
