% Use an exported policy in MATLAB or GNU Octave: close the loop on a linearised IP02 model.
%
%   sip export --weights policy.json --format matlab --out export/
%   octave-cli --no-gui -p export examples/octave/use_export.m
%
% SIP_POLICY_ACTION (written by `sip export`) is the deployed action, the same numbers as the
% Rust inference to 1e-8. Here it balances the discrete linear model of the paper's plant for
% 10 s from a 2 deg tilt; in Simulink, put SIP_POLICY_ACTION in a MATLAB Function block.
dt = 0.02;
% The plant linearised about upright, x' = A x + B u: `sip_dynamics::linearize` of the paper's
% appendix parameters (the model `sip lqr` designs on), to 6 digits; stepped by explicit Euler.
A = [0 0 1 0; 0 0 0 1; 0 1.495189 -11.607337 -0.004821; 0 25.655334 -26.364332 -0.082729];
B = [0; 0; 1.524414; 3.462479];
s = [0; 2 * pi / 180; 0; 0];
worst = 0;
for k = 1:500
  u = max(-10, min(10, sip_policy_action(s)));
  s = s + dt * (A * s + B * u);
  worst = max(worst, abs(s(2)));
end
printf('largest |alpha| over 10 s: %.2f deg; final x = %.1f mm\n', worst * 180 / pi, s(1) * 1e3);
if worst > 12 * pi / 180
  error('the exported policy did not balance the linear model');
end
