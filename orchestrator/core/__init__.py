"""The master: slaves, the signal bus, the algorithms, the native stepper, observers. Knows
no robot and no scenario file.
"""
