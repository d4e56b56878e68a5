"""Benchmarks behind ``gears bench``, one module each: ``sensors`` (cube + sphere extraction and
cache size, against the published way in the same run), ``metrics`` (ms per frame of the four
metrics; ``--against REV`` times a git revision's metrics code in the same run), ``predict``
(one window through the whole method), ``train`` (network training steps, the 30-frame
inference path), ``pools`` (starting the stages' process pools) and ``render`` (a video frame
of hand-and-object panels, against matplotlib's 3-D axes in the same run). Each prints its
figures."""
