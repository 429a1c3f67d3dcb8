"""Tests of the controller-in-the-loop simulator: airframe files, the fleet and its autopilot."""
