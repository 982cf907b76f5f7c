% The lab's single-pendulum fit (COMTEST ANALYSIS/MATLAB/Model_SingelPendelCOMrot.m: model, error, start
% values, clipping), minimized by a transcription of MATLAB's fminsearch (Lagarias et al. 1998: initial
% simplex 5 % of each nonzero start value, reflection 1, expansion 2, contractions and shrink 1/2,
% TolX = TolFun = 1e-4, at most 200 n iterations and evaluations). Octave's own fminsearch is a
% different method (nmsmax: a regular simplex as wide as the largest start value), which wanders off
% on this error. Usage: octave-cli lab_fit.m TF.txt J mgh  (TF.txt: rows freq_hz re im).
% Prints the fitted Ki Kp Kd Wp Td Kpas Bpas before clipping, the error, the evaluations.
1;
function e = lab_err(x, Fd, TF, J, mgh)
  Ki = x(1); Kp = x(2); Kd = x(3); Wp = x(4); Td = x(5); Kpas = x(6); Bpas = x(7);
  w = 2*pi*Fd; s = 1i*w;
  Bi = J*s.*s - mgh*ones(size(w));
  TD = cos(w*Td) - 1i*sin(w*Td);
  PIDTD = (Kd*(s.*s) + Kp*s + Ki).*TD;
  num = Wp*PIDTD + Kpas*s + Bpas*(s.*s);
  den = s.*Bi + PIDTD + Kpas*s + Bpas*(s.*s);
  tf = num./den;
  d2 = (TF - tf)./abs(TF + tf);
  e = real(mean(d2(2:end-1).*conj(d2(2:end-1))));
end
function [x, fx, nf] = matlab_fminsearch(f, x0, maxfun_)
  n = numel(x0); tolx = 1e-4; tolf = 1e-4; maxfun = maxfun_; maxiter = 200*n;
  v = zeros(n, n+1); fv = zeros(1, n+1);
  v(:,1) = x0(:); fv(1) = f(x0(:));
  for j = 1:n
    y = x0(:);
    if y(j) ~= 0, y(j) = 1.05*y(j); else, y(j) = 0.00025; end
    v(:,j+1) = y; fv(j+1) = f(y);
  end
  [fv, k] = sort(fv); v = v(:,k);
  nf = n + 1; it = 1;
  while nf < maxfun && it < maxiter
    if max(abs(fv(1) - fv(2:n+1))) <= tolf && max(max(abs(v(:,2:n+1) - v(:,ones(1,n))))) <= tolx
      break;
    end
    xbar = sum(v(:,1:n), 2)/n;
    xr = 2*xbar - v(:,end); fxr = f(xr); nf = nf + 1;
    shrink = false;
    if fxr < fv(1)
      xe = 3*xbar - 2*v(:,end); fxe = f(xe); nf = nf + 1;
      if fxe < fxr, v(:,end) = xe; fv(end) = fxe; else, v(:,end) = xr; fv(end) = fxr; end
    elseif fxr < fv(n)
      v(:,end) = xr; fv(end) = fxr;
    elseif fxr < fv(end)
      xc = 1.5*xbar - 0.5*v(:,end); fxc = f(xc); nf = nf + 1;
      if fxc <= fxr, v(:,end) = xc; fv(end) = fxc; else, shrink = true; end
    else
      xcc = 0.5*xbar + 0.5*v(:,end); fxcc = f(xcc); nf = nf + 1;
      if fxcc < fv(end), v(:,end) = xcc; fv(end) = fxcc; else, shrink = true; end
    end
    if shrink
      for j = 2:n+1
        v(:,j) = v(:,1) + 0.5*(v(:,j) - v(:,1)); fv(j) = f(v(:,j));
      end
      nf = nf + n;
    end
    [fv, k] = sort(fv); v = v(:,k); it = it + 1;
  end
  x = v(:,1); fx = fv(1);
end
args = argv();
d = load(args{1}); Fd = d(:,1).'; TF = (d(:,2) + 1i*d(:,3)).';
J = str2double(args{2}); mgh = str2double(args{3});
if numel(args) > 3, maxfun = str2double(args{4}); else, maxfun = 1400; end
[x, fx, nf] = matlab_fminsearch(@(x) lab_err(x, Fd, TF, J, mgh), [77 950 250 0.8 0.15 90 60], maxfun);
printf('%.17g ', x); printf('\n%.17g %d\n', fx, nf);
