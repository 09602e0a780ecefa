"""Tests that can fail: each entry breaks the implementation on purpose (a copy of the repository in
a temporary directory) and runs the test that must catch it; the script reports the exit status
(1 = the test failed, as it must). Each mutant is a fresh process (cache off); the slow tier runs
this script (``tests/test_dsmc_physics.py::test_mutants_are_caught``).

    python tests/mutants.py            # all mutants (~6 min on 2 CPUs)
    python tests/mutants.py 0 6        # only mutants 0 and 6
"""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

SRC = str(pathlib.Path(__file__).resolve().parents[1])
TMP = tempfile.mkdtemp(prefix="jaxcouette-mutants-")
MUTANTS = [
 ("critical_for scatter (inverse index reversed)", "jaxcouette/critical.py",
  "    vals = np.array([_CRITICAL_MEMO[key(v)] for v in zu])  # (distinct z, 3)",
  "    vals = np.array([_CRITICAL_MEMO[key(v)] for v in zu])[::-1]  # MUTANT",
  "tests/test_critical.py::test_critical_for_scatters_back_correctly"),
 ("default rule with 64 nodes instead of 128", "jaxcouette/quadrature.py",
  '    "default": LogTrapezoid(128),', '    "default": LogTrapezoid(64),',
  "tests/test_ffunctions.py::test_rules_and_levels"),
 ("precise rule with 120 nodes instead of 192", "jaxcouette/quadrature.py",
  '    "precise": LogTrapezoid(192),', '    "precise": LogTrapezoid(120),',
  "tests/test_ffunctions.py::test_against_mpmath_precise tests/test_gas.py::test_mp30_gamma_and_rheology"),
 ("custom model laws ignored (gk laws used)", "jaxcouette/models.py",
  "        return ImpurityRates(*self.rates_fn(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio,\n                                            size_ratio=size_ratio))",
  "        return get_model('gk').rates(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio, size_ratio=size_ratio)",
  "tests/test_impurity.py::test_custom_model_against_independent_reference"),
 ("gamma off by 1e-11 relative", "jaxcouette/gas.py",
  "        gamma=gamma,\n", "        gamma=gamma * (1 + 1e-11),\n",
  "tests/test_gas.py::test_mp30_gamma_and_rheology"),
 ("chi off by 1e-11 relative", "jaxcouette/impurity.py",
  None, None, "tests/test_impurity.py::test_mp30_chi_and_rheology"),
 ("continuation from a state restarts the random stream", "jaxcouette/dsmc/run.py",
  "            st = st._replace(key=keys)\n", "            st = st._replace(key=keys, step=st.step * 0)\n",
  "tests/test_dsmc.py::test_chunking_and_table_sizes_do_not_change_results"),
 ("walls emit at 1.1 T_w", "jaxcouette/dsmc/step.py",
  "    sq_up = jnp.sqrt(params.wall_temperature_upper / m).astype(dt)",
  "    sq_up = jnp.sqrt(1.1 * params.wall_temperature_upper / m).astype(dt)",
  "tests/test_dsmc.py::test_walls_emit_a_flux_maxwellian_at_the_wall_temperature"),
 # the fast DSMC physics tier (tests/test_dsmc_physics.py): 2 % errors in collisions, measure, hcs
 ("BGK collision frequency 2 % high", "jaxcouette/dsmc/collisions.py",
  "        nu2 = g.n * jnp.sqrt(g.T)\n", "        nu2 = 1.02 * g.n * jnp.sqrt(g.T)\n",
  "tests/test_dsmc_physics.py::test_usf_gas_and_tracer_at_threshold"),
 ("hard-sphere NTC candidates 2 % too many", "jaxcouette/dsmc/collisions.py",
  "        x = 0.5 * n2c * (n2c - 1.0) * (C / N2) * S * (2.0 * smax2.astype(jnp.float64)) * h\n",
  "        x = 1.02 * 0.5 * n2c * (n2c - 1.0) * (C / N2) * S * (2.0 * smax2.astype(jnp.float64)) * h\n",
  "tests/test_dsmc_physics.py::test_hard_sphere_collision_rate_at_equilibrium"),
 ("USF P_yy/p measured 2 % high", "jaxcouette/dsmc/measure.py",
  '"Pyy": P[1, 1] / p, "kappa"', '"Pyy": 1.02 * P[1, 1] / p, "kappa"',
  "tests/test_dsmc_physics.py::test_usf_gas_and_tracer_at_threshold"),
 ("USF chi measured 2 % low", "jaxcouette/dsmc/measure.py",
  '(("chi", f["T"][0] / T),', '(("chi", 0.98 * f["T"][0] / T),',
  "tests/test_dsmc_physics.py::test_usf_gas_and_tracer_at_threshold"),
 ("HCS cooling rate 2 % low", "jaxcouette/dsmc/step.py",
  "    zeta = jnp.log(e0 / e1) / (params.dt * nu0 * jnp.sqrt(T0))\n",
  "    zeta = 0.98 * jnp.log(e0 / e1) / (params.dt * nu0 * jnp.sqrt(T0))\n",
  "tests/test_dsmc_physics.py::test_hcs_cooling_rate_against_first_sonine"),
 # the likelihood (jaxcouette/fit/likelihood.py): whitening that drops the correlations of a point
 ("likelihood whitening ignores the off-diagonal covariance", "jaxcouette/fit/likelihood.py",
  "    L = jnp.linalg.cholesky(S)\n", "    L = jnp.linalg.cholesky(S * jnp.eye(S.shape[-1]))\n",
  "tests/test_fit_reference.py::test_same_as_before_by_default"),
]
only = sys.argv[1:]
rows = []
for i, (name, path, old, new, test) in enumerate(MUTANTS):
    if only and str(i) not in only:
        continue
    d = os.path.join(TMP, str(i))
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(SRC, d, ignore=shutil.ignore_patterns(".venv", ".git", ".pytest_cache", "out", "__pycache__"))
    p = os.path.join(d, path); s = open(p).read()
    if old is None:  # chi mutant: scale the returned chi
        old = "chi=chi"
        assert s.count(old) >= 1, name
        s = s.replace(old, "chi=chi * (1 + 1e-11)", 1)
    else:
        assert s.count(old) == 1, (name, s.count(old))
        s = s.replace(old, new)
    open(p, "w").write(s)
    env = dict(os.environ, PYTHONPATH=d, JAXCOUETTE_TEST_CACHE="off", JAXCOUETTE_CACHE_DIR="off")
    t = time.time()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-x", "-p", "no:cacheprovider", *test.split()],
                       cwd=d, env=env, capture_output=True, text=True)
    last = [l for l in r.stdout.splitlines() if l.strip()][-1]
    err = next((l for l in r.stdout.splitlines() if l.startswith("E ")), "")
    rows.append(dict(mutant=name, test=test, rc=r.returncode, summary=last, first_error=err[:200], s=round(time.time() - t)))
    print(json.dumps(rows[-1]), flush=True)
shutil.rmtree(TMP, ignore_errors=True)
bad = [r["mutant"] for r in rows if r["rc"] != 1]
print("not caught:", bad if bad else "none")
sys.exit(1 if bad else 0)
