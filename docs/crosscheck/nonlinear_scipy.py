"""Independent cross-check of hipso's nonlinear simulation with scipy.

The paper's plant (eqs. 17-23: cart, pendulum and the load pressure P_L), the paper's printed
gains in the printed controller realization (x_c' = A_c x_c + b_c eps, A_c the observer
companion of D(s) = s^2 + 2 s + 1, b_c = [f2, f1], u = f_x . x_lin + x_c[1]) and the reference
generator x_r' = A_r x_r, x_r(0) = [0, 1], at nominal q, integrated by scipy's Radau at
rtol = 1e-10. Compare with

    hipso montecarlo --runs 1 --sampling percent --variation 0 --nonlinear --csv run.csv

whose ise (trapezoid over the 1 ms samples, as here) and steady_state_error it reproduces.
Run: python3 docs/crosscheck/nonlinear_scipy.py  (numpy, scipy)
"""

import numpy as np
from scipy.integrate import solve_ivp

m1, m2, I2, L, g, b = 1.5, 0.2, 0.006, 0.3, 9.81, 65.0
Ap, Vt, Kq, Cleak, Kc, beta = 6.33e-4, 0.468, 1.02, 0.0, 1.65e-11, 689e6
f = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6]
fe, fx = f[:2], np.array(f[2:])
d1, d2 = 2.0, 1.0
Ac = np.array([[-d1, 1.0], [-d2, 0.0]])
bc = np.array([fe[1], fe[0]])
Ar = np.array([[0.0, 1.0], [-d2, -d1]])


def rhs(t, z):
    x, v, th, om, pl = z[:5]
    xc, xr = z[5:7], z[7:9]
    xlin = np.array([v, th - np.pi, om, pl])
    u = fx @ xlin + xc[1]
    eps = xlin[1] - xr[0]
    st, ct = np.sin(th), np.cos(th)
    m11, m12, m22 = m1 + m2, m2 * L * ct, I2 + m2 * L * L
    r1 = Ap * pl - b * v + m2 * L * om * om * st
    r2 = -m2 * L * g * st
    det = m11 * m22 - m12 * m12
    dz = np.empty(9)
    dz[0], dz[1] = v, (m22 * r1 - m12 * r2) / det
    dz[2], dz[3] = om, (m11 * r2 - m12 * r1) / det
    dz[4] = 4 * beta / Vt * (-Ap * v - (Cleak + Kc) * pl + Kq * u)
    dz[5:7] = Ac @ xc + bc * eps
    dz[7:9] = Ar @ xr
    return dz


z0 = np.zeros(9)
z0[2] = np.pi
z0[7:9] = [0.0, 1.0]
t = np.arange(30001) * 1e-3
sol = solve_ivp(rhs, (0, 30), z0, method="Radau", t_eval=t, rtol=1e-10, atol=1e-13)
assert sol.status == 0, sol.message
err = (sol.y[2] - np.pi) - sol.y[7]
ise = np.sum(0.5 * np.diff(t) * (err[:-1] ** 2 + err[1:] ** 2))
print(f"ise {ise:.12e}  steady_state_error {abs(err[-1]):.12e}")
