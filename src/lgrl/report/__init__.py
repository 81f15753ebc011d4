"""Plots of learning curves and affordance selection, and evaluation videos."""
