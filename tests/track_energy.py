"""The discrete energy u'Ku/2 + v'Mv/2 of the reduced track (rail band and sleeper chains with their
couplings), shared by the energy-conservation tests of the band and the envelope kernels."""
import numpy as np

from padopt.dynamics.integrator import blocks_matvec2, partition, sym_band_matvec2, widen


def reduced_track_energy(tr, arrays, ch):
    """energy(u, v) (J) over the reduced track's DOFs (rail first, then the chains) of track `tr` with its
    solver's arrays and chains."""
    nr = tr.n_rail_dof
    Kr = widen(partition(tr.K, nr, tr.info["slice_offset"]).rail, arrays.rail_mass.shape[1])

    def apply(band, blocks, coupling, x):
        out = np.zeros_like(x)
        sym_band_matvec2(band, x[:nr], 0 * band, x[:nr], out[:nr])
        blocks_matvec2(blocks, x[nr:], 0 * blocks, x[nr:], ch.off, ch.ptr, out[nr:])
        if coupling is not None:
            np.add.at(out, ch.dof, coupling * x[nr + ch.row])
            np.add.at(out[nr:], ch.row, coupling * x[ch.dof])
        return out

    def energy(u, v):
        return 0.5 * u @ apply(Kr, ch.K, ch.k_value, u) + 0.5 * v @ apply(arrays.rail_mass, ch.M, None, v)

    return energy
