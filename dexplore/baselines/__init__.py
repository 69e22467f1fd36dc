"""Table 1 baselines: AnyTeleop retargeting (dex-retargeting) for the strict tracker."""
