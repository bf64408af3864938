% octave_design.m -- the CLI benchmark's Octave reference (benchmarks/bench_cli.py).
%
%   octave --no-gui --norc -q benchmarks/octave_design.m OUTDIR
%
% What `symfdi design` does for the DC motor of design/dc_motor.toml with a
% Luenberger observer (poles at 10 x the plant poles) and a discrete Kalman
% observer ([Thesis] Eqs 4.1-4.2, Table 4.1; Q, R as in that spec), written by
% hand as an Octave user would: the Jacobian of Eqs 4.1-4.2 at the operating
% point coded by hand, the equilibrium, place on (A', C'), c2d (zero-order
% hold, Ts = 1 ms), dlqe, and each design saved as JSON.
pkg load control
args = argv();
out = args{1};
Ra = 1.52; La = 6.82e-3; Psi = 0.33; J = 0.0192; MFl = 0.36e-3;
VA = 12.0; ML = 0.1; Ts = 1e-3;
% Jacobian of the dynamics (Eqs 4.1-4.2; linear, so the same at every point)
A = [-Ra/La, -Psi/La; Psi/J, -MFl/J];
B = [1/La; 0];
Ed = [0; -1/J];
C = eye(2);
x_op = -A \ (B*VA + Ed*ML);             % equilibrium of the operating point
% Luenberger: observer poles at 10 x the plant poles
L = place(A', C', 10*eig(A))';
% discrete Kalman on the ZOH model: predictor gain L = A_d K (dlqe's M is K)
sysd = c2d(ss(A, [B, Ed], C, 0), Ts, 'zoh');
Ad = sysd.a;
Q = diag([1.7e-4, 6.8e-6]); R = diag([1.0e-4, 1.0e-2]);
[K, P] = dlqe(Ad, eye(2), C, Q, R);
Lk = Ad*K;
if ~exist(out, 'dir'), mkdir(out); end
fid = fopen(fullfile(out, 'luenberger.json'), 'w');
fprintf(fid, '%s', jsonencode(struct('kind', 'luenberger', 'L', L, 'x_op', x_op, ...
                                     'observer_poles', real(eig(A - L*C)))));
fclose(fid);
fid = fopen(fullfile(out, 'kalman.json'), 'w');
fprintf(fid, '%s', jsonencode(struct('kind', 'kalman', 'L', Lk, 'K', K, 'P', P, ...
                                     'observer_poles', abs(eig(Ad - Lk*C)))));
fclose(fid);
