// tb_cnn -- self-checking testbench of cnn_chip (not synthesizable: delays, files, $display).
//
// Reads, from the run directory, `cnn_config.vh` (the chip's parameters, STEPS and NFT, written
// by cnn_array/rtl_verify.py) and the memory images: the export's *.hex, the lane ROMs and tap lists, ntaps.hex
// (the tap-list lengths), x0.hex / w0.hex (initial state, addr = cell * L + layer) and
// nwords.hex (the number of host words of each step: n_loads x L when the force words changed,
// else 0) and forces.hex (those words, {cell * L + layer, force word}, in step order).
// Then: reset, wait for the chip's initialisation, load the initial state, and for each of the
// STEPS steps let the host write the step's forces through the modelled bus, run the step and
// count its cycles (busy high). Writes `dump.txt`:
//   step <k> <cycles counted here> <cycles counted by the chip> <events>
//   u <L*N words, cell-major, layer-minor>
//   w <...>
// Self-checks: the two cycle counts agree with each other and with the closed form of
// docs/microarch.md, computed here from the same images; fixed cells keep their words.
// Prints "tb_cnn: PASS ..." or "tb_cnn: FAIL ..." last. With +nodump only the step lines are
// written (the state readout is skipped: for timing the simulation itself).
`timescale 1ns / 1ns

module tb_cnn;
    `include "cnn_fixed.vh"
    `include "cnn_config.vh"

    localparam integer N = ROWS * COLS;
    localparam integer G = (SV != 0 && W < K) ? W : K;
    localparam integer RWB = cnn_abits(ROWS);
    localparam integer CCW = cnn_abits(COLS);
    localparam integer LWB = cnn_abits(L);
    localparam integer FAW = cnn_abits(N * L);
    localparam integer LANES = (BUS_NUM + BUS_DEN - 1) / BUS_DEN;
    localparam integer HWW = FAW + SB;
    localparam integer NFD = (NFT > 0) ? NFT : 1;

    reg clk, rst, step_req, ld_en, ld_b;
    reg [31:0] nwords;
    reg [RWB-1:0] ld_r, dbg_r;
    reg [CCW-1:0] ld_c, dbg_c;
    reg [LWB-1:0] ld_p, dbg_p;
    reg [SB-1:0] ld_u;
    reg [VB-1:0] ld_w;
    wire ready, busy;
    wire [7:0] take;
    wire [31:0] chip_cycles, events;
    wire [SB-1:0] dbg_u;
    wire [VB-1:0] dbg_w;
    wire [LANES*HWW-1:0] hwords;

    reg [HWW-1:0] fw [0:NFD-1];
    reg [31:0] nw [0:STEPS-1];
    reg [SB-1:0] x0 [0:N*L-1];
    reg [VB-1:0] w0 [0:N*L-1];
    reg [15:0] nt [0:L-1];
    reg fixm [0:N-1];
    integer hp;

    genvar gl;
    generate
        for (gl = 0; gl < LANES; gl = gl + 1) begin : g_host
            assign hwords[gl*HWW +: HWW] = (hp + gl < NFD) ? fw[hp + gl] : {HWW{1'b0}};
        end
    endgenerate

    cnn_chip #(.ROWS(ROWS), .COLS(COLS), .L(L), .P(P), .K(K), .W(W), .SV(SV), .D(D), .B(B), .HW(HW),
               .BUS_LAT(BUS_LAT), .BUS_NUM(BUS_NUM), .BUS_DEN(BUS_DEN), .SB(SB), .SF(SF), .VB(VB),
               .VF(VF), .CB(CB), .CF(CF), .TK(TK), .EF(EF), .DITHER(DITHER), .SEED(SEED), .AB(AB), .KIND(KIND), .RMODE(RMODE), .OMODE(OMODE),
               .AMODE(AMODE), .BND_R(BND_R), .BND_C(BND_C), .TMAX(TMAX),
               .BIAS_LS(BIAS_LS), .NBW(NBW), .HAS_COEF(HAS_COEF),
               .HAS_SELF(HAS_SELF), .HAS_INPUT(HAS_INPUT), .HAS_BIAS(HAS_BIAS),
               .HAS_FIXED(HAS_FIXED), .HAS_NBR(HAS_NBR)) dut (
        .clk(clk), .rst(rst), .ready(ready), .step_req(step_req), .nwords(nwords),
        .host_words(hwords), .host_take(take), .busy(busy), .step_cycles(chip_cycles),
        .events(events), .ld_en(ld_en), .ld_b(ld_b), .ld_r(ld_r), .ld_c(ld_c), .ld_p(ld_p), .ld_u(ld_u),
        .ld_w(ld_w), .dbg_r(dbg_r), .dbg_c(dbg_c), .dbg_p(dbg_p), .dbg_u(dbg_u), .dbg_w(dbg_w));

    // one clock cycle: inputs settle, rising edge, then the host advances past the words the
    // bus accepted in that cycle
    reg [7:0] took;
    task tick;
        begin
            #1;
            took = take;
            clk = 1'b1;
            #1;
            hp = hp + took;
            clk = 1'b0;
        end
    endtask

    integer fd, k, c, p, cnt, expect, fails, sumc, pe, c0, c1, live, maxc, host, halo, limit, sent;
    integer n_steps, n_cells, n_layers;   // loop bounds as variables: keeps Verilator from unrolling
    reg dump;
    reg signed [63:0] word;

    initial begin
        clk = 1'b0;
        rst = 1'b1;
        step_req = 1'b0;
        ld_en = 1'b0;
        ld_b = 1'b0;
        nwords = 32'd0;
        ld_r = 0; ld_c = 0; ld_p = 0; ld_u = 0; ld_w = 0;
        dbg_r = 0; dbg_c = 0; dbg_p = 0;
        hp = 0;
        fails = 0;
        n_steps = STEPS;
        dump = !$test$plusargs("nodump");
        n_cells = N;
        n_layers = L;
        $readmemh("x0.hex", x0);
        $readmemh("w0.hex", w0);
        $readmemh("ntaps.hex", nt);
        $readmemh("nwords.hex", nw);
        if (NFT > 0)
            $readmemh("forces.hex", fw);
        for (c = 0; c < N; c = c + 1)
            fixm[c] = 1'b0;
        if (HAS_FIXED != 0)
            $readmemh("fixed.hex", fixm);

        // the closed form (docs/microarch.md), from the images
        sumc = 0;
        for (p = 0; p < L; p = p + 1)
            sumc = sumc + (nt[p] + G - 1) / G;
        maxc = 0;
        for (pe = 0; pe < P; pe = pe + 1) begin
            c0 = (pe * COLS) / P;
            c1 = ((pe + 1) * COLS) / P;
            live = 0;
            for (c = 0; c < N; c = c + 1)
                if (c % COLS >= c0 && c % COLS < c1 && !fixm[c])
                    live = live + 1;
            if (live * sumc > maxc)
                maxc = live * sumc;
        end
        halo = (P > 1) ? (2 * ROWS * L + HW - 1) / HW : 0;
        limit = 4 * (BUS_LAT + (NFD * BUS_DEN + BUS_NUM - 1) / BUS_NUM + halo + D + maxc + B) + 100000;

        fd = $fopen("dump.txt", "w");
        tick;
        tick;
        rst = 1'b0;
        hp = 0;
        cnt = 0;
        while (!ready && cnt < limit) begin
            tick;
            cnt = cnt + 1;
        end
        if (!ready) begin
            $display("tb_cnn: FAIL initialisation did not finish in %0d cycles", limit);
            $finish;
        end
        for (k = 0; k < 2; k = k + 1)             // both banks (fixed cells are never written back)
            for (c = 0; c < n_cells; c = c + 1)
                for (p = 0; p < n_layers; p = p + 1) begin
                    ld_en = 1'b1;
                    ld_b = k[0];
                    ld_r = c / COLS;
                    ld_c = c % COLS;
                    ld_p = p;
                    ld_u = x0[c * L + p];
                    ld_w = w0[c * L + p];
                    tick;
                end
        ld_en = 1'b0;

        sent = 0;
        for (k = 0; k < n_steps; k = k + 1) begin
            host = (nw[k] > 0) ? BUS_LAT + (nw[k] * BUS_DEN + BUS_NUM - 1) / BUS_NUM : 0;
            expect = host + halo + (D - 1) + maxc + B;
            sent = sent + nw[k];
            nwords = nw[k];
            step_req = 1'b1;
            tick;
            step_req = 1'b0;
            cnt = 0;
            while (busy && cnt < limit) begin
                tick;
                cnt = cnt + 1;
            end
            if (cnt != chip_cycles || cnt != expect || hp != sent) begin
                fails = fails + 1;
                if (fails <= 5)
                    $display("tb_cnn: step %0d: %0d cycles counted, chip says %0d, closed form %0d, host words %0d",
                             k, cnt, chip_cycles, expect, hp);
            end
            $fwrite(fd, "step %0d %0d %0d %0d\n", k, cnt, chip_cycles, events);
            if (dump) $fwrite(fd, "u");
            for (c = 0; c < n_cells && dump; c = c + 1)
                for (p = 0; p < n_layers; p = p + 1) begin
                    dbg_r = c / COLS;
                    dbg_c = c % COLS;
                    dbg_p = p;
                    tick;                           // synchronous read: the word follows a clock
                    word = $signed(dbg_u);
                    $fwrite(fd, " %0d", word);
                    if (fixm[c] && dbg_u != x0[c * L + p]) begin
                        fails = fails + 1;
                        if (fails <= 5)
                            $display("tb_cnn: step %0d: fixed cell %0d layer %0d changed", k, c, p);
                    end
                end
            if (dump) $fwrite(fd, "\nw");
            for (c = 0; c < n_cells && dump; c = c + 1)
                for (p = 0; p < n_layers; p = p + 1) begin
                    dbg_r = c / COLS;
                    dbg_c = c % COLS;
                    dbg_p = p;
                    tick;                           // synchronous read: the word follows a clock
                    word = $signed(dbg_w);
                    $fwrite(fd, " %0d", word);
                end
            if (dump) $fwrite(fd, "\n");
        end
        $fclose(fd);
        if (fails == 0)
            $display("tb_cnn: PASS %0d steps, cycle counts match the closed form", STEPS);
        else
            $display("tb_cnn: FAIL %0d checks failed", fails);
        $finish;
    end
endmodule
