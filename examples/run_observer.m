% run_observer.m -- run an observer exported by symfdi (NAME.mat) on recorded data.
%
% Set before running this script (MATLAB or Octave):
%   matfile  path of NAME.mat, written by `symfdi design SPEC --format mat`
%   u        known inputs, m x N (one column per sample)
%   y        measurements, p x N
%   t        1 x N sample times, equally spaced (continuous designs only)
%   z0       optional: initial observer state (default zeros)
% then call it by name (addpath the folder holding it; `run(file)` would change
% into that folder, so a relative matfile would not be found):
%   addpath('examples'); matfile = 'build/dc_motor/luenberger.mat'; run_observer
% Result:
%   xhat     n x N state estimates, xhat(:, k) at sample k
%
% Linear kinds: luenberger, kalman, uio.  A discrete design runs as exported
% (a discrete kalman design is the predictor xhat[k|k-1]); a continuous one is
% sampled with c2d, holding u and y constant over each step (zero-order hold).
if exist('OCTAVE_VERSION', 'builtin'), pkg load control; end
s = load(matfile);
A = s.plant_A;  B = s.plant_B;  C = s.plant_C;  D = s.plant_D;
n = size(A, 1);
switch s.kind
  case {'luenberger', 'kalman'}   % x' = A x + B u + L (y - C x - D u)
    Ao = A - s.L*C;   Bo = [B - s.L*D, s.L];
    Co = eye(n);      Do = zeros(n, size(Bo, 2));
  case 'uio'                      % z' = F z + T B u + K (y - D u), x = z + H (y - D u)
    Ao = s.F;         Bo = [s.T*B - s.K*D, s.K];
    Co = eye(n);      Do = [-s.H*D, s.H];
  otherwise
    error('run_observer: kind %s is nonlinear; use the generated C code', s.kind);
end
if strcmp(s.time, 'continuous')
  [Ao, Bo] = ssdata(c2d(ss(Ao, Bo, Co, Do), t(2) - t(1), 'zoh'));
end
w = [u; y];
if ~exist('z0', 'var'), z0 = zeros(n, 1); end
z = z0;
xhat = zeros(n, size(w, 2));
for k = 1:size(w, 2)
  xhat(:, k) = Co*z + Do*w(:, k);
  z = Ao*z + Bo*w(:, k);
end
