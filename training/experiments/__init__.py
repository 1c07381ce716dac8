"""Measurement probes that explain a figure of the report (they import the product's code, never copy it); the
trainers and the evaluations the report is made of live in training.generator / training.tracker."""
