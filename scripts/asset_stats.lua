-- Measured clearance and disassembly-distance distributions of the AutoMate set (when its
-- directory is given or ../shared is present) and of the default generated set.
--   build/iwm scripts/asset_stats.lua [out_dir] [automate_dir]
-- Writes <out_dir>/asset_stats.csv (one row per assembly), asset_stats.md (summary table) and
-- asset_stats.svg (histograms). out_dir defaults to docs/figures.
local out_dir = arg[1] or "docs/figures"
local automate_dir = arg[2]
if not automate_dir then
  local shared = os.getenv("IWM_SHARED_DIR") or "../shared"
  local f = io.open(shared .. "/assets/automate/plug_grasps.json", "r")
  if f then f:close(); automate_dir = shared .. "/assets/automate" end
end
os.execute("mkdir -p '" .. out_dir .. "'")

local sets = {}
local gen = iwm.assets.default_set()
for _, a in ipairs(gen) do a:measure() end
sets[#sets + 1] = {name = "generated", list = gen}
if automate_dir then
  sets[#sets + 1] = {name = "automate", list = iwm.assets.load_automate(automate_dir)}
else
  iwm.log.warn("asset_stats: no AutoMate directory; only the generated set is summarised")
end

local rows = {}
local csv = {"set,id,family,clearance_mm,geometric_disassembly_mm,dataset_disassembly_mm"}
for _, s in ipairs(sets) do
  s.clear, s.lift, s.data = {}, {}, {}
  for _, a in ipairs(s.list) do
    local i = a:info()
    local c, g, d = i.clearance_m * 1e3, i.geometric_disassembly_m * 1e3, i.disassembly_dist_m * 1e3
    s.clear[#s.clear + 1], s.lift[#s.lift + 1], s.data[#s.data + 1] = c, g, d
    csv[#csv + 1] = string.format("%s,%s,%s,%.4f,%.3f,%.3f", s.name, i.id, i.family or "", c, g, d)
  end
end
local f = assert(io.open(out_dir .. "/asset_stats.csv", "w"))
f:write(table.concat(csv, "\n"), "\n")
f:close()

local function quantile(t, q)
  local s = {}
  for i, v in ipairs(t) do s[i] = v end
  table.sort(s)
  local x = q * (#s - 1) + 1
  local lo = math.floor(x)
  local hi = math.min(lo + 1, #s)
  return s[lo] + (s[hi] - s[lo]) * (x - lo)
end
local function count(t, pred)
  local n = 0
  for _, v in ipairs(t) do if pred(v) then n = n + 1 end end
  return n
end

local md = {"| set | n | clearance mm: min / p10 / median / p90 / max | < 0.05 mm | < 0 (overlap) |" ..
            " disassembly mm (geometric): min / median / max | dataset value: median |",
            "|---|---|---|---|---|---|---|"}
for _, s in ipairs(sets) do
  md[#md + 1] = string.format("| %s | %d | %.3f / %.3f / %.3f / %.3f / %.3f | %d | %d | %.1f / %.1f / %.1f | %.1f |",
    s.name, #s.clear, quantile(s.clear, 0), quantile(s.clear, 0.1), quantile(s.clear, 0.5),
    quantile(s.clear, 0.9), quantile(s.clear, 1), count(s.clear, function(v) return v < 0.05 end),
    count(s.clear, function(v) return v < -0.005 end), quantile(s.lift, 0), quantile(s.lift, 0.5),
    quantile(s.lift, 1), quantile(s.data, 0.5))
end
f = assert(io.open(out_dir .. "/asset_stats.md", "w"))
f:write(table.concat(md, "\n"), "\n")
f:close()
print(table.concat(md, "\n"))

-- SVG: two histogram panels (clearance, disassembly distance), one colour per set.
local W, H, pad = 900, 360, 50
local colours = {generated = "#1f77b4", automate = "#d62728"}
local svg = {string.format('<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d" font-family="sans-serif" font-size="12">', W, H),
             '<rect width="100%" height="100%" fill="white"/>'}
local function panel(x0, title, key, lo, hi, bins)
  local pw, ph = W / 2 - pad * 1.5, H - 2 * pad
  local counts, maxc = {}, 1
  for si, s in ipairs(sets) do
    counts[si] = {}
    for b = 1, bins do counts[si][b] = 0 end
    for _, v in ipairs(s[key]) do
      local b = math.floor((math.max(lo, math.min(hi - 1e-9, v)) - lo) / (hi - lo) * bins) + 1
      counts[si][b] = counts[si][b] + 1
      maxc = math.max(maxc, counts[si][b])
    end
  end
  svg[#svg + 1] = string.format('<text x="%g" y="%g" font-size="14">%s</text>', x0, pad - 20, title)
  svg[#svg + 1] = string.format('<line x1="%g" y1="%g" x2="%g" y2="%g" stroke="black"/>', x0, pad + ph, x0 + pw, pad + ph)
  svg[#svg + 1] = string.format('<line x1="%g" y1="%g" x2="%g" y2="%g" stroke="black"/>', x0, pad, x0, pad + ph)
  local bw = pw / bins / #sets
  for si, s in ipairs(sets) do
    for b = 1, bins do
      local hgt = counts[si][b] / maxc * ph
      svg[#svg + 1] = string.format('<rect x="%.1f" y="%.1f" width="%.1f" height="%.1f" fill="%s" opacity="0.8"/>',
        x0 + (b - 1) * pw / bins + (si - 1) * bw, pad + ph - hgt, bw, hgt, colours[s.name])
    end
  end
  for t = 0, 4 do
    local v = lo + (hi - lo) * t / 4
    svg[#svg + 1] = string.format('<text x="%.1f" y="%g" text-anchor="middle">%g</text>', x0 + pw * t / 4, pad + ph + 16, v)
  end
  svg[#svg + 1] = string.format('<text x="%g" y="%g" text-anchor="end">%d</text>', x0 - 4, pad + 10, maxc)
end
panel(pad, "measured clearance (mm; left bin holds overlaps)", "clear", -0.1, 1.7, 18)
panel(W / 2 + pad / 2, "geometric disassembly distance (mm)", "lift", 0, 72, 18)
for si, s in ipairs(sets) do
  svg[#svg + 1] = string.format('<rect x="%g" y="%g" width="12" height="12" fill="%s"/><text x="%g" y="%g">%s (%d)</text>',
    W - 170, 8 + 16 * (si - 1), colours[s.name], W - 152, 18 + 16 * (si - 1), s.name, #s.clear)
end
svg[#svg + 1] = "</svg>"
f = assert(io.open(out_dir .. "/asset_stats.svg", "w"))
f:write(table.concat(svg, "\n"), "\n")
f:close()
print("wrote " .. out_dir .. "/asset_stats.{csv,md,svg}")
