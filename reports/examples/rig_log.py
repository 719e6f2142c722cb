"""A simulated rig: log an excitation experiment as the CSV ``cartpole identify`` reads.

Run ``python -m reports.examples.rig_log LOG.csv``. The "rig" is a cart-pole whose parameters
the identification is meant to find (heavier cart, lighter and shorter rod, less friction
than the paper's plant, and some viscous friction). For 20 s its rod is held upright by an
LQR designed on the paper's plant (the owner's first guess) while a multisine force of twice
the friction dead zone shakes the cart; quantised cart and rod encoders (plant.ENCODERS)
record x and theta at 1 kHz. On a real rig, log the same four columns: t, x, theta, u.
"""
import sys

from analysis.identification.excitation import excitation_log
from analysis.identification.logfile import write_log
from plant import PAPER, PlantParams

RIG = PlantParams(M=6.5, m=3.5, l=0.8, J=0.0, b=1.5, mu=0.22, g=9.8, friction="paper",
                  force_limit=500.0, name="rig")

if __name__ == "__main__":
    if len(sys.argv) != 2 or not sys.argv[1].endswith(".csv"):
        sys.exit("usage: python -m reports.examples.rig_log LOG.csv")
    log = excitation_log(RIG, t_final=20.0, design=PAPER, seed=0)
    path = write_log(sys.argv[1], log)
    print(f"wrote {path}: {len(log['t'])} rows over {log['t'][-1]:g} s, cart within "
          f"{log['max_abs_x']:.3f} m of the centre")
