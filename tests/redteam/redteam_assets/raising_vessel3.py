"""A third-party pythonfmu3 Model Exchange "vessel" whose derivative function raises from t_raise on."""
import math

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Variability, ModelExchange

STATES = ("x", "y", "psi", "u", "v", "r")
START = {"x": 0.7, "y": 0.7, "psi": 0.0, "u": 0.0, "v": 0.0, "r": 0.0}
INPUTS = ("tau_u", "tau_r", "f_u", "f_v", "f_r")


class RaisingVessel3(Fmi3SlaveBase, ModelExchange):

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "raises in get_continuous_state_derivatives from t_raise on"
        self.time = 0.0
        self.t_raise = 0.52
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        vr = 1
        for s in STATES:
            setattr(self, s, START[s])
            setattr(self, f"der_{s}", 0.0)
            self.register_variable(Float64(s, causality=Fmi3Causality.output, start=START[s],
                                           variability=Fmi3Variability.continuous, initial=Fmi3Initial.exact))
            self.register_variable(Float64(f"der_{s}", causality=Fmi3Causality.local,
                                           variability=Fmi3Variability.continuous, derivative=vr))
            vr += 2
        for name in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.input, start=0.0,
                                           variability=Fmi3Variability.continuous))
        self.register_variable(Float64("t_raise", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, start=0.52))

    def get_continuous_state_derivatives(self):
        if self.time >= self.t_raise:
            raise RuntimeError("the model cannot go on")
        c, s = math.cos(self.psi), math.sin(self.psi)
        d = [self.u * c - self.v * s, self.u * s + self.v * c, self.r,
             (self.tau_u + self.f_u - 20.0 * self.u) / 100.0, (self.f_v - 20.0 * self.v) / 100.0,
             (self.tau_r + self.f_r - 20.0 * self.r) / 50.0]
        for n, v in zip(STATES, d):
            setattr(self, f"der_{n}", v)
        return d
