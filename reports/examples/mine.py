"""The "your own controller" of docs/controllers.md: save it as ``mine.py`` beside your plant file and run
``cartpole compare --params rig.toml --controller Mine=mine:Mine`` (or, from this package,
``--controller Mine=reports.examples.mine:Mine``)."""


class Mine:
    dt = 0.01
    def reset(self): pass  # noqa: E301, E704
    def __call__(self, t, s): return -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]  # noqa
