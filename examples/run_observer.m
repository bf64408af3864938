% run_observer.m -- run an observer exported by symfdi (NAME.mat) on recorded data.
%
% Set before running this script (MATLAB or Octave):
%   matfile  path of NAME.mat, written by `symfdi design SPEC --format mat`
%   u        known inputs as the plant gives them (absolute, the plant's units), m x N
%   y        measurements as the plant gives them (absolute), p x N
%   t        1 x N sample times, equally spaced (continuous designs only)
%   xhat0    optional: initial estimate, n x 1 (default s.xhat0 = x_op, the operating point)
% then call it by name (addpath the folder holding it; `run(file)` would change
% into that folder, so a relative matfile would not be found):
%   addpath('examples'); matfile = 'build/dc_motor/luenberger.mat'; run_observer
% Result:
%   xhat     n x N state estimates in absolute units, xhat(:, k) at sample k
%   r        p x N residuals y - yhat
%
% The exported matrices act on deviations from the operating point: this script
% subtracts u_op and y_op from u and y, adds x_op to the estimate, and feeds the
% equilibrium residual F(x_op, u_op, d_op) (0 at an exact equilibrium) as a
% constant input, so that fed u = u_op and y = y_op at an equilibrium it stays
% at xhat = x_op.  Linear kinds: luenberger, kalman, uio, fdo-hinf (r = V (y - yhat)).  A discrete design
% runs as exported (a discrete kalman design is the predictor xhat[k|k-1]); a
% continuous one is sampled with c2d, holding u and y constant over each step
% (zero-order hold).  The recursive Kalman filter (steady = false: its gain
% changes every sample) is refused; use its generated C code.
if exist('OCTAVE_VERSION', 'builtin'), pkg load control; end
s = load(matfile);
if ~isfield(s, 'y_op')
  error('run_observer: %s has no operating point (schema %s); export it again', matfile, s.schema);
end
A = s.plant_A;  B = s.plant_B;  C = s.plant_C;  D = s.plant_D;
n = size(A, 1);  m = size(B, 2);  p = size(C, 1);
x_op = s.x_op(:);  u_op = s.u_op(:);  y_op = s.y_op(:);  r_op = s.equilibrium_residual(:);
if strcmp(s.kind, 'kalman') && isfield(s, 'steady') && s.steady == 0
  error(['run_observer: %s is the recursive Kalman filter (steady = false), whose gain ' ...
         'K_k changes every sample; this script runs time-invariant observers only: use ' ...
         'the generated C code (symfdi design --format c), or design it with steady = true'], ...
        matfile);
end
switch s.kind
  case {'luenberger', 'kalman', 'fdo-hinf'}   % x' = A x + B u + L (y - C x - D u)
    Ao = A - s.L*C;   Bo = [B - s.L*D, s.L];
    Co = eye(n);      Do = zeros(n, m + p);
  case 'uio'                      % z' = F z + T B u + K (y - D u), x = z + H (y - D u)
    Ao = s.F;         Bo = [s.T*B - s.K*D, s.K];
    Co = eye(n);      Do = [-s.H*D, s.H];
  otherwise
    error('run_observer: kind %s is nonlinear; use the generated C code', s.kind);
end
c = Co \ (r_op - Do(:, m+1:end)*(C*r_op));   % how the residual reaches z (docs/design-file.md)
Bo = [Bo, c];  Do = [Do, zeros(n, 1)];       % ... through a constant input 1
if strcmp(s.time, 'continuous')
  [Ao, Bo] = ssdata(c2d(ss(Ao, Bo, Co, Do), t(2) - t(1), 'zoh'));
end
N = size(y, 2);
w = [bsxfun(@minus, u, u_op); bsxfun(@minus, y, y_op); ones(1, N)];
if ~exist('xhat0', 'var'), xhat0 = s.xhat0(:); end
z = Co \ (xhat0(:) - x_op - Do*w(:, 1));     % so that xhat(:, 1) = xhat0
xhat = zeros(n, N);
r = zeros(p, N);
for k = 1:N
  xhat(:, k) = x_op + Co*z + Do*w(:, k);
  r(:, k) = y(:, k) - y_op - C*(xhat(:, k) - x_op) - D*w(1:m, k);
  if isfield(s, 'V'), r(:, k) = s.V*r(:, k); end   % fdo-hinf: r = V (y - yhat)
  z = Ao*z + Bo*w(:, k);
end
