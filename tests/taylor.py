"""The Taylor test shared by the gradient tests: for a gradient g of f, the first-order remainder
|f(x + h d) - f(x)| falls as h and the second-order remainder |f(x + h d) - f(x) - h g.d| as h^2; the observed
orders over halvings of h are asserted. A wrong gradient leaves the second order at 1."""
import numpy as np


def remainder_orders(f, x, d, df_d, h0: float, halvings: int = 4):
    """Observed orders of the first- and second-order Taylor remainders of f at x along d (df_d = f'(x) d)."""
    f0 = np.asarray(f(x), float)
    hs = h0 / 2.0 ** np.arange(halvings + 1)
    steps = [np.asarray(f(x + h * d), float) - f0 for h in hs]  # f evaluated once per h
    r1 = np.array([np.linalg.norm(s) for s in steps])
    r2 = np.array([np.linalg.norm(s - h * np.asarray(df_d)) for s, h in zip(steps, hs)])
    return np.log2(r1[:-1] / r1[1:]), np.log2(r2[:-1] / r2[1:])


def assert_taylor(f, x, d, df_d, h0):
    first, second = remainder_orders(f, x, d, df_d, h0)
    assert np.allclose(first, 1.0, atol=0.1), first
    assert np.allclose(second, 2.0, atol=0.1), second
