function opts = optimoptions(solver, varargin)
% Validation helper, not part of shape_grading: GNU Octave 7 has no optimoptions, which
% pwcmp's pw_scale.m calls once as optimoptions('fminunc', 'SpecifyObjectiveGradient', g,
% 'Display', d). This maps those two options onto Octave's optimset so that pw_scale.m runs
% unchanged. If the environment variable PWCMP_TOL is set (e.g. 1e-12), TolFun and TolX are
% set to it (and MaxIter/MaxFunEvals raised) to check that the optimum does not depend on
% fminunc's default stopping tolerances.
args = {};
for k = 1:2:numel(varargin)
  switch varargin{k}
    case 'SpecifyObjectiveGradient'
      g = varargin{k+1};
      if islogical(g) || isnumeric(g)
        if g, g = 'on'; else, g = 'off'; end
      end
      args(end+1:end+2) = {'GradObj', g};
    case 'Display'
      args(end+1:end+2) = {'Display', varargin{k+1}};
    otherwise
      error('optimoptions shim: option %s is not mapped', varargin{k});
  end
end
tol = getenv('PWCMP_TOL');
if ~isempty(tol)
  t = str2double(tol);
  args(end+1:end+8) = {'TolFun', t, 'TolX', t, 'MaxIter', 100000, 'MaxFunEvals', 1000000};
end
opts = optimset(args{:});
end
