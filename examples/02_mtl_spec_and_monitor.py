"""
Write an MTL specification and monitor it
=========================================

A spec in the library's text syntax, evaluated offline (strong and weak views of the
paper's Definitions 1 and 2, and robustness) and online, one sample at a time, with the
monitor. The trace is a leader flying back and forth between two stations.
"""

import matplotlib.pyplot as plt
import numpy as np

from intermittent_env.mtl import Box, Monitor, parse, robustness, robustness_signal, satisfies

regions = {
    "G1": Box((-22, 8, -2.5), (-18, 12, 7.5)),
    "G2": Box((23, -2, -2.5), (27, 2, 7.5)),
    "D": Box((-30, -30, 1), (30, 30, 13)),
}
phi = parse("G F[0,6] (in(y0, G1) | in(y0, G2)) & G in(y0, D)")
print(phi)

# 40 samples: from G1 to G2 and back, a station every 6 samples
s = np.linspace(0, 4 * np.pi, 40)
y0 = np.stack([-20 + 22.5 * (1 - np.cos(s)), 10 - 10 * (1 - np.cos(s)) / 2,
               np.full_like(s, 5.0)], axis=1)
trace = {"y0": y0}

print("weakly satisfied:", satisfies(phi, trace, t=0, view="weak", regions=regions))
print("strongly satisfied:", satisfies(phi, trace, t=0, view="strong", regions=regions))
print("weak robustness:", robustness(phi, trace, view="weak", regions=regions))

monitor = Monitor(phi, regions)
online = []
for k in range(len(y0)):
    monitor.update({"y0": y0[k]})
    online.append(monitor.weak_robustness)
print("online verdict after the last sample:", monitor.verdict)
print("online weak robustness:", online[-1])

# %%
# Robustness of ``G in(y0, D)`` at every sample, computed for all of them at once.
rho = robustness_signal(parse("G in(y0, D)"), trace, view="weak", regions=regions)
plt.plot(rho)
plt.xlabel("sample")
plt.ylabel("weak robustness (m)")
plt.show()
