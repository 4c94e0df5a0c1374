#!/usr/bin/env python3
"""Writes tests/oracle/filtfilt_reference.csv: SciPy's zero-lag Butterworth of a fixed signal,
the reference for anatomik::signal (tests/regression/issue_0016_filter.rs).

    python3 tests/oracle/filtfilt_reference.py > tests/oracle/filtfilt_reference.csv

The signal (100 Hz, 300 samples): a 1.3 Hz sine, a 17 Hz sine of a fifth of its amplitude, a
ramp and a step at sample 150; and its first 7 samples alone (a run shorter than the default
padding, filtered with padlen = len - 1). Columns: x, filtfilt at 6 Hz, filtfilt at 12 Hz;
then the short run with padlen 6 at 6 Hz.
"""
import math
import scipy
from scipy.signal import butter, filtfilt

rate = 100.0
x = [
    math.sin(2 * math.pi * 1.3 * i / rate)
    + 0.2 * math.sin(2 * math.pi * 17 * i / rate + 0.4)
    + 0.004 * i
    + (0.5 if i >= 150 else 0.0)
    for i in range(300)
]
cols = []
for fc in (6.0, 12.0):
    b, a = butter(2, fc / (rate / 2))
    cols.append(filtfilt(b, a, x))
b, a = butter(2, 6.0 / (rate / 2))
short = filtfilt(b, a, x[:7], padlen=6)
print("# scipy %s: x, filtfilt(butter(2, 6/50)), filtfilt(butter(2, 12/50)); short run (7) at 6 Hz" % scipy.__version__)
for i in range(300):
    print("%.17g,%.17g,%.17g" % (x[i], cols[0][i], cols[1][i]))
for v in short:
    print("short,%.17g" % v)
