-- SVG plots and CSV tables for results people can open: no dependency, atomic writes.
--   local plot = require("iwm.plot")
--   plot.lines{path=, title=, xlabel=, ylabel=, series={{name=, x={...}, y={...}}, ...},
--              ymin=, ymax=, ylog=, width=, height=}   a line chart (one polyline per series;
--                                                 a series with lo= and hi= tables gets a shaded
--                                                 band, e.g. a 95% interval; ylog: log10 axis,
--                                                 values <= 0 are skipped)
--   plot.bars{path=, title=, ylabel=, labels={...}, values={...}, ymin=, ymax=}
--   plot.histogram{path=, title=, xlabel=, values={...}, bins=}
--   plot.write_csv(path, header, rows)            header = {"a","b"}, rows = {{1,2},...}
--   plot.read_csv(path)                           -> {header = {...}, rows = {{a = "1", ...}, ...}}
--                                                 (cells as strings; quoted cells allowed)
local plot = {}

local PALETTE = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
                 "#7f7f7f", "#bcbd22", "#17becf"}

local function esc(s)
  return (tostring(s):gsub("&", "&amp;"):gsub("<", "&lt;"):gsub(">", "&gt;"):gsub('"', "&quot;"))
end

local function fmt(v)
  if v == math.floor(v) and math.abs(v) < 1e6 then return string.format("%.0f", v) end
  return string.format("%.3g", v)
end

-- "Nice" tick positions covering [lo, hi].
local function ticks(lo, hi, n)
  if hi <= lo then hi = lo + 1 end
  local raw = (hi - lo) / (n or 5)
  local mag = 10 ^ math.floor(math.log(raw, 10))
  local step = mag
  for _, m in ipairs({1, 2, 2.5, 5, 10}) do
    if m * mag >= raw then step = m * mag; break end
  end
  local out = {}
  local t = math.ceil(lo / step - 1e-9) * step
  while t <= hi + 1e-9 * step do out[#out + 1] = t; t = t + step end
  return out
end

local function range(values, lo, hi)
  local mn, mx = math.huge, -math.huge
  for _, v in ipairs(values) do
    if v == v and v ~= math.huge and v ~= -math.huge then
      mn = math.min(mn, v); mx = math.max(mx, v)
    end
  end
  if mn == math.huge then mn, mx = 0, 1 end
  if mx == mn then mx = mn + 1 end
  return lo or mn, hi or mx
end

-- A canvas with plot area, axes and labels; returns helpers to map data to pixels.
local function frame(o, xlo, xhi, ylo, yhi, xticks)
  local W, H = o.width or 720, o.height or 420
  local L, R, Tp, B = 70, 20, 40, 55
  local pw, ph = W - L - R, H - Tp - B
  local svg = {string.format(
    '<svg xmlns="http://www.w3.org/2000/svg" width="%.6g" height="%.6g" viewBox="0 0 %.6g %.6g" ' ..
    'font-family="sans-serif" font-size="12">', W, H, W, H),
    string.format('<rect width="%.6g" height="%.6g" fill="white"/>', W, H)}
  local function X(x) return L + (x - xlo) / (xhi - xlo) * pw end
  local function Y(y) return Tp + ph - (y - ylo) / (yhi - ylo) * ph end
  for _, t in ipairs(ticks(ylo, yhi, 5)) do
    svg[#svg + 1] = string.format('<line x1="%.6g" y1="%.1f" x2="%.6g" y2="%.1f" stroke="#ddd"/>',
                                  L, Y(t), L + pw, Y(t))
    svg[#svg + 1] = string.format('<text x="%.6g" y="%.1f" text-anchor="end">%s</text>', L - 6,
                                  Y(t) + 4, fmt(t))
  end
  if xticks ~= false then
    for _, t in ipairs(ticks(xlo, xhi, 6)) do
      svg[#svg + 1] = string.format('<text x="%.1f" y="%.6g" text-anchor="middle">%s</text>',
                                    X(t), Tp + ph + 18, fmt(t))
    end
  end
  svg[#svg + 1] = string.format('<rect x="%.6g" y="%.6g" width="%.6g" height="%.6g" fill="none" stroke="#333"/>',
                                L, Tp, pw, ph)
  if o.title then
    svg[#svg + 1] = string.format('<text x="%.6g" y="24" text-anchor="middle" font-size="15">%s</text>',
                                  W / 2, esc(o.title))
  end
  if o.xlabel then
    svg[#svg + 1] = string.format('<text x="%.1f" y="%.6g" text-anchor="middle">%s</text>', L + pw / 2,
                                  H - 12, esc(o.xlabel))
  end
  if o.ylabel then
    svg[#svg + 1] = string.format(
      '<text x="16" y="%.6g" text-anchor="middle" transform="rotate(-90 16 %.6g)">%s</text>',
      Tp + ph / 2, Tp + ph / 2, esc(o.ylabel))
  end
  return svg, X, Y, {L = L, T = Tp, pw = pw, ph = ph}
end

local function finish(svg, path)
  svg[#svg + 1] = "</svg>\n"
  iwm.write_file(path, table.concat(svg, "\n"))
  return path
end

function plot.lines(o)
  iwm.check_options(o, {path = "string", title = "string?", xlabel = "string?", ylabel = "string?",
                        series = "table", xmin = "number?", xmax = "number?", ymin = "number?",
                        ymax = "number?", ylog = "boolean?", width = "number?", height = "number?"},
                    "plot.lines")
  -- ylog: plot log10(y); non-positive values are left out.
  local function ty(v)
    if not o.ylog then return v end
    if v == nil or v ~= v or v <= 0 then return 0 / 0 end
    return math.log(v, 10)
  end
  local xs, ys = {}, {}
  for i, s in ipairs(o.series) do
    assert(type(s.x) == "table" and type(s.y) == "table" and #s.x == #s.y,
           "plot.lines: series " .. i .. " needs x and y tables of equal length")
    assert((s.lo == nil) == (s.hi == nil) and (s.lo == nil or (#s.lo == #s.x and #s.hi == #s.x)),
           "plot.lines: series " .. i .. " needs both lo and hi, as long as x")
    for k = 1, #s.x do
      xs[#xs + 1] = s.x[k]; ys[#ys + 1] = ty(s.y[k])
      if s.lo then ys[#ys + 1] = ty(s.lo[k]); ys[#ys + 1] = ty(s.hi[k]) end
    end
  end
  local xlo, xhi = range(xs, o.xmin, o.xmax)
  local ylo, yhi = range(ys, o.ymin and ty(o.ymin), o.ymax and ty(o.ymax))
  local svg, X, Y, box = frame(o.ylog and setmetatable({ylabel = (o.ylabel or "") .. " (log10)"},
                                                       {__index = o}) or o, xlo, xhi, ylo, yhi)
  for i, s in ipairs(o.series) do
    local color = s.color or PALETTE[(i - 1) % #PALETTE + 1]
    if s.lo then
      local up, down = {}, {}
      for k = 1, #s.x do
        local a, b = ty(s.lo[k]), ty(s.hi[k])
        if a == a and b == b then
          up[#up + 1] = string.format("%.1f,%.1f", X(s.x[k]), Y(b))
          table.insert(down, 1, string.format("%.1f,%.1f", X(s.x[k]), Y(a)))
        end
      end
      if #up > 0 then
        svg[#svg + 1] = string.format('<polygon fill="%s" fill-opacity="0.18" stroke="none" points="%s %s"/>',
                                      color, table.concat(up, " "), table.concat(down, " "))
      end
    end
    local pts = {}
    for k = 1, #s.x do
      local v = ty(s.y[k])
      if v == v then pts[#pts + 1] = string.format("%.1f,%.1f", X(s.x[k]), Y(v)) end
    end
    svg[#svg + 1] = string.format('<polyline fill="none" stroke="%s" stroke-width="2" points="%s"/>',
                                  color, table.concat(pts, " "))
    if s.name then
      local ly = box.T + 16 * i
      svg[#svg + 1] = string.format('<line x1="%.6g" y1="%.6g" x2="%.6g" y2="%.6g" stroke="%s" stroke-width="3"/>',
                                    box.L + 10, ly, box.L + 30, ly, color)
      svg[#svg + 1] = string.format('<text x="%.6g" y="%.6g">%s</text>', box.L + 36, ly + 4, esc(s.name))
    end
  end
  return finish(svg, o.path)
end

function plot.bars(o)
  iwm.check_options(o, {path = "string", title = "string?", ylabel = "string?", xlabel = "string?",
                        labels = "table", values = "table", ymin = "number?", ymax = "number?",
                        width = "number?", height = "number?", color = "string?"}, "plot.bars")
  assert(#o.labels == #o.values, "plot.bars: labels and values must have the same length")
  local ylo, yhi = range(o.values, o.ymin or 0, o.ymax)
  local n = math.max(#o.values, 1)
  local svg, _, Y, box = frame(o, 0, n, ylo, yhi, false)
  local bw = box.pw / n
  for i, v in ipairs(o.values) do
    local x = box.L + (i - 1) * bw
    svg[#svg + 1] = string.format('<rect x="%.1f" y="%.1f" width="%.1f" height="%.1f" fill="%s"/>',
                                  x + bw * 0.1, Y(v), bw * 0.8, math.max(0, Y(ylo) - Y(v)),
                                  o.color or PALETTE[1])
    if n <= 40 then
      svg[#svg + 1] = string.format(
        '<text x="%.1f" y="%.6g" text-anchor="end" font-size="10" transform="rotate(-45 %.1f %.6g)">%s</text>',
        x + bw / 2, box.T + box.ph + 12, x + bw / 2, box.T + box.ph + 12, esc(o.labels[i]))
    end
  end
  return finish(svg, o.path)
end

function plot.histogram(o)
  iwm.check_options(o, {path = "string", title = "string?", xlabel = "string?", ylabel = "string?",
                        values = "table", bins = "integer?", width = "number?", height = "number?"},
                    "plot.histogram")
  local bins = o.bins or 20
  local lo, hi = range(o.values)
  local counts = {}
  for b = 1, bins do counts[b] = 0 end
  for _, v in ipairs(o.values) do
    local b = math.min(bins, math.floor((v - lo) / (hi - lo) * bins) + 1)
    counts[b] = counts[b] + 1
  end
  local _, cmax = range(counts, 0)
  local svg, X, Y = frame({title = o.title, xlabel = o.xlabel, ylabel = o.ylabel or "count",
                           width = o.width, height = o.height}, lo, hi, 0, cmax)
  for b = 1, bins do
    local x0, x1 = lo + (b - 1) * (hi - lo) / bins, lo + b * (hi - lo) / bins
    svg[#svg + 1] = string.format('<rect x="%.1f" y="%.1f" width="%.1f" height="%.1f" fill="%s" stroke="white"/>',
                                  X(x0), Y(counts[b]), X(x1) - X(x0), Y(0) - Y(counts[b]), PALETTE[1])
  end
  return finish(svg, o.path)
end

local function csv_cell(v)
  local s = type(v) == "number" and string.format("%.10g", v) or tostring(v == nil and "" or v)
  if s:find('[,"\n]') then s = '"' .. s:gsub('"', '""') .. '"' end
  return s
end

function plot.write_csv(path, header, rows)
  assert(type(path) == "string", "plot.write_csv: path must be a string")
  assert(type(header) == "table" and type(rows) == "table",
         "plot.write_csv: header and rows must be tables")
  local out = {}
  local cells = {}
  for i, h in ipairs(header) do cells[i] = csv_cell(h) end
  out[1] = table.concat(cells, ",")
  for r, row in ipairs(rows) do
    assert(type(row) == "table", "plot.write_csv: row " .. r .. " must be a table")
    cells = {}
    for i = 1, #header do cells[i] = csv_cell(row[i]) end
    out[#out + 1] = table.concat(cells, ",")
  end
  iwm.write_file(path, table.concat(out, "\n") .. "\n")
  return path
end

-- One CSV line -> cells (RFC 4180 quoting: "a,b" and doubled quotes).
local function split_csv_line(line)
  local cells, i, n = {}, 1, #line
  while i <= n + 1 do
    if line:sub(i, i) == '"' then
      local buf, j = {}, i + 1
      while true do
        local c = line:sub(j, j)
        if c == "" then error("unterminated quoted cell", 0) end
        if c == '"' then
          if line:sub(j + 1, j + 1) == '"' then buf[#buf + 1] = '"'; j = j + 2
          else j = j + 1; break end
        else buf[#buf + 1] = c; j = j + 1 end
      end
      cells[#cells + 1] = table.concat(buf)
      i = j + 1
    else
      local j = line:find(",", i, true) or (n + 1)
      cells[#cells + 1] = line:sub(i, j - 1)
      i = j + 1
    end
  end
  return cells
end

function plot.read_csv(path)
  assert(type(path) == "string", "plot.read_csv: path must be a string")
  local text = iwm.read_file(path)
  local header, rows, lineno = nil, {}, 0
  for line in text:gmatch("([^\n]*)\n?") do
    lineno = lineno + 1
    if line ~= "" then
      local ok, cells = pcall(split_csv_line, line)
      if not ok then error(string.format("plot.read_csv: %s line %d: %s", path, lineno, cells), 2) end
      if not header then
        header = cells
      else
        local r = {}
        for k, h in ipairs(header) do r[h] = cells[k] end
        rows[#rows + 1] = r
      end
    end
  end
  if not header then error("plot.read_csv: " .. path .. " has no header line", 2) end
  return {header = header, rows = rows}
end

return plot
