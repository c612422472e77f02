"""A PID position controller as a pythonfmu FMU: the slave a user writes to try their own controller.

``own_controller.py`` builds it with ``pythonfmu build`` (here ``FmuBuilder.build_FMU``). Inputs: the
measured screw angle ``theta`` and the reference ``theta_ref`` [rad]; output: the motor torque
``torque`` [N.m]. The rule, on the sample at the end of each communication step of size ``h``
(the measured angle there, the backward rectangle for the integral, a backward difference through
a first-order filter of time constant ``Tf`` for the derivative)::

    e_k = theta_ref_k - theta_k
    I_k = I_(k-1) + h * e_k
    D_k = (Tf * D_(k-1) + Kd * (e_k - e_(k-1))) / (Tf + h)
    u_k = Kp * e_k + Ki * I_k + D_k

With ``Kd = 0`` this is the project's PI (``Kc = Kp``, ``tau = 1/Ki``), step for step.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PID(Fmi2Slave):
    author = "a user of ballscrew-cosim"
    description = "PID position controller of a ball-screw drive"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.theta = 0.0
        self.theta_ref = 0.0
        self.torque = 0.0
        self.Kp = 125.0  # [N.m/rad]
        self.Ki = 20.0  # [N.m/(rad.s)]
        self.Kd = 0.0  # [N.m.s/rad]
        self.Tf = 1e-3  # [s] derivative filter
        self.integral = 0.0
        self.derivative = 0.0
        self.previous_error = 0.0
        self.register_variable(Real("theta", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("theta_ref", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("torque", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        for gain in ("Kp", "Ki", "Kd", "Tf"):
            self.register_variable(Real(gain, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.previous_error = self.theta_ref - self.theta
        self.torque = self.Kp * self.previous_error

    def do_step(self, current_time, step_size):
        e = self.theta_ref - self.theta
        self.integral += step_size * e
        self.derivative = (self.Tf * self.derivative + self.Kd * (e - self.previous_error)) / (self.Tf + step_size)
        self.previous_error = e
        self.torque = self.Kp * e + self.Ki * self.integral + self.derivative
        return True
