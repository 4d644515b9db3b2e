"""Leaderboards: the results store, tables and plots, the regression gate and `zerohoi benchmark`.

Submodules import their heavy dependencies (matplotlib, ray, the baselines) lazily, so importing
this package is cheap.
"""
