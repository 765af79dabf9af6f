"""Measurements in: the measurement CSV (measurements), foreign layouts (ipa, csv_import), what a rigid
body's points and a 6-D pose give the fit (rigid_body), and the screening before any work
(plausibility). The first room of the data flow: data -> screening -> calibrate -> file -> report."""
